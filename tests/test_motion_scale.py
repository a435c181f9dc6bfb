"""The translation's scale from the loop's own motion (vs_lightning.servo.motion_scale)."""
import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import integrate_twist, matrix_to_axis_angle, relative_pose, se3_exp
from vs_lightning.servo.motion_scale import MotionScale, ScaledPose
from vs_lightning.servo.task import Measurement


def _loop(scale: MotionScale, s_true: float, steps: int = 30, gain: float = 0.25, noise_m: float = 0.0, seed: int = 0):
    """A PBVS loop whose estimate is ``s_true`` × the truth (+ a bias shared by all iterations and
    noise); returns the scales after each iteration and the final true distance."""
    rng = np.random.default_rng(seed)
    T_w_cs = np.eye(4)
    T_w_c = T_w_cs @ se3_exp(np.array([0.12, -0.05, 0.08, 0.05, -0.08, 0.03]))
    bias = np.array([0.004, -0.002, 0.001])
    scales = []
    for _ in range(steps):
        T = relative_pose(T_w_c, T_w_cs)
        t_hat = s_true * T[:3, 3] + bias + noise_m * rng.standard_normal(3)
        s = scale.observe(t_hat)
        scales.append(s)
        twist = gain * np.concatenate([t_hat / s, matrix_to_axis_angle(T[None, :3, :3])[0]])
        scale.moved(twist)
        T_w_c = integrate_twist(T_w_c, twist)
    return np.array(scales), float(np.linalg.norm(relative_pose(T_w_c, T_w_cs)[:3, 3]))


@pytest.mark.parametrize("s_true", [0.4, 1.0, 2.5])
def test_the_scale_of_a_scaled_estimate_is_recovered_from_the_commanded_steps(s_true):
    # t̂ = s·t + a shared bias: the bias cancels in the step equation, the scale is found within a
    # few per cent once enough motion was seen, and the loop converges at the gain's own rate
    scales, final = _loop(MotionScale(enabled=True), s_true)
    assert scales[0] == 1.0  # no evidence before the first step
    assert abs(scales[-1] - s_true) / s_true < 0.1
    _, final_off = _loop(MotionScale(enabled=False), s_true)
    if s_true < 1:  # an underestimate slows the loop down; the scale puts the gain back
        assert final < final_off
    # noisy estimates: still near the truth (the fit averages over the steps)
    noisy, _ = _loop(MotionScale(enabled=True), s_true, noise_m=0.002)
    assert abs(np.median(noisy[-10:]) - s_true) / s_true < 0.3


def test_off_bounds_and_reset():
    off = MotionScale()
    assert not off.enabled and _loop(off, 2.0)[0].max() == 1.0
    clipped = MotionScale(enabled=True, bounds=(0.5, 2.0))
    assert _loop(clipped, 5.0)[0][-1] == 2.0
    clipped.reset()
    assert clipped.scale == 1.0 and clipped.observe(np.ones(3)) == 1.0
    for bad, match in (({"memory": 0}, "memory"), ({"bounds": [2, 3]}, "bounds"), ({"colour": 1}, "unknown")):
        with pytest.raises(VSLightningError, match=rf"controller\.motion_scale: .*{match}"):
            MotionScale.from_settings(bad, "controller.motion_scale")


def test_scaled_pose_divides_the_translation_and_keeps_the_raw_one_for_the_fit():
    class Fixed:
        def set_desired(self, desired):
            self.desired = desired

        def measure(self, current):
            return Measurement(np.array([0.02, 0.0, 0.0, 0.0, 0.01, 0.0]), None,
                               {"translation_m": 0.02, "rotation_deg": 0.57}, info={"tracked": False})

    scale = MotionScale(enabled=True, min_evidence_mm=0.0)
    feature = ScaledPose(Fixed(), scale)
    feature.set_desired("desired")
    assert feature.desired == "desired"  # the wrapped feature's attributes pass through
    m = feature.measure(None)
    assert np.allclose(m.error, [0.02, 0, 0, 0, 0.01, 0]) and m.info["motion_scale"] == 1.0
    # the camera moved 10 mm towards a goal whose estimate did not change, twice (the first step is
    # the second's instrument): the estimate's scale is 0 there (clipped to the lower bound), and
    # the translation is divided by it
    for _ in range(2):
        feature.moved(np.array([0.01, 0, 0, 0, 0, 0]))
        m = feature.measure(None)
    assert m.info["motion_scale"] == scale.bounds[0]
    assert np.isclose(m.sizes["translation_m"], 0.02 / scale.bounds[0]) and m.error[4] == 0.01


def test_the_cnn_controller_with_motion_scale_servos_a_training_family_episode():
    # a real servo episode: the shipped network in a training-family scene, its translation divided
    # by the scale the loop fitted on its own steps (reported per iteration), and the loop converges
    from vs_lightning.servo.controllers import CNNController
    from vs_lightning.servo.onpolicy import rollouts

    ctrl = CNNController(ckpt="shipped", motion_scale={"enabled": True})
    assert type(ctrl.feature).__name__ == "ScaledPose" and ctrl.feature.network_every >= 1
    scales = []
    measure = ctrl.feature.measure

    def measured(current):
        m = measure(current)
        scales.append(m.info["motion_scale"])
        return m

    ctrl.feature.measure = measured
    (run,) = rollouts(ctrl, n_scenes=1, episodes_per_scene=1, max_iterations=30)
    t = run.result.traces["t_err_mm"]
    assert len(scales) == run.result.iterations and scales[0] == 1.0
    assert all(ctrl.feature.motion_scale.bounds[0] <= s <= ctrl.feature.motion_scale.bounds[1] for s in scales)
    assert len(set(scales)) > 1  # fitted once enough motion was seen
    assert t[-1] < 0.2 * t[0]
    # off (the default): the network's feature itself, no wrapper
    assert type(CNNController(ckpt="shipped").feature).__name__ == "NetworkPose"


def test_a_tracked_step_can_start_from_the_last_estimate_moved_by_the_commanded_twist():
    # controller.tracking.predict: exp(twist)⁻¹ · T̂ — the desired camera seen from where the camera
    # moved to (the truth after a step of the free flyer), and a bad value is a clear error
    from vs_lightning.servo.controllers import CNNController, moved_xi, tracking_settings

    T_c_cs = se3_exp(np.array([0.03, -0.01, 0.02, 0.02, -0.01, 0.03]))
    xi = np.concatenate([T_c_cs[:3, 3], matrix_to_axis_angle(T_c_cs[None, :3, :3])[0]])
    twist = 0.25 * xi
    T_w_c = integrate_twist(np.eye(4), twist)
    truth = relative_pose(T_w_c, T_c_cs)  # the desired camera at T_c_cs of the world origin
    got = moved_xi(xi, twist)
    assert np.allclose(got[:3], truth[:3, 3], atol=1e-9)
    assert np.allclose(got[3:], matrix_to_axis_angle(truth[None, :3, :3])[0], atol=1e-9)
    assert tracking_settings({"predict": True})["predict"] is True
    with pytest.raises(VSLightningError, match=r"controller\.tracking\.predict='yes': expected true or false"):
        tracking_settings({"predict": "yes"})
    ctrl = CNNController(ckpt="shipped", tracking={"predict": True})
    assert ctrl.feature.predict and ctrl.tracking["predict"]
