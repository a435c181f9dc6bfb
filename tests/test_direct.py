"""Direct (photometric) refinement (``controller.photometric``): on real renders with the rendered
inverse depth it recovers small motions from a no-motion start, keeps a pure rotation free of
translation, leaves two identical images at zero, and bad settings are clear errors."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.models.direct import DirectRefiner

SHIPPED = Path(__file__).resolve().parents[1] / "src" / "vs_lightning" / "weights" / "cpu_long.pt"
W, H, GRID = 128, 96, (24, 32)  # the shipped network's input and its 1/4 map grid


def _motion(t_mm, axis_deg):
    from scipy.spatial.transform import Rotation

    D = np.eye(4)
    D[:3, :3] = Rotation.from_rotvec(np.deg2rad(np.asarray(axis_deg, float))).as_matrix()
    D[:3, 3] = np.asarray(t_mm, float) / 1000.0
    return D


@pytest.fixture(scope="module")
def scene():
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.servo.episodes import sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    cam = SimpleNamespace(width=W, height=H, fovy_deg=60.0)
    renderer, info = build_scene(builtin_kind("office"), "office", cam)
    T_w_cs, _ = sample_desired(info, renderer, np.random.default_rng(3))
    desired, _ = renderer.render(T_w_cs)

    def pair(D):
        """(current image, its inverse depth on the map grid, ξ of T_c_cs) for the current pose T_w_cs·D."""
        from vs_lightning.geometry import relative_pose
        from scipy.spatial.transform import Rotation

        rgb, depth = renderer.render(T_w_cs @ D)
        rho = cv2.resize(np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0).astype(np.float32),
                         (GRID[1], GRID[0]), interpolation=cv2.INTER_AREA)
        T = relative_pose(T_w_cs @ D, T_w_cs)
        xi = np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])
        return rgb, rho, xi

    yield SimpleNamespace(desired=desired, pair=pair, focal=PinholeCamera.from_fov(W, H, 60.0).focal)
    del renderer, info


def _chw(rgb):
    return rgb.transpose(2, 0, 1).astype(np.float32)


@pytest.mark.parametrize("t_mm, rot_deg", [((8.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((0.0, -5.0, 6.0), (0.3, 0.0, 0.2)),
                                           ((20.0, 10.0, -10.0), (0.0, 1.0, 0.0))])
def test_recovers_a_small_motion_from_a_no_motion_start(scene, t_mm, rot_deg):
    rgb, rho, truth = scene.pair(_motion(t_mm, rot_deg))
    ref = DirectRefiner(iterations=10)
    a, b = ref.prepare(_chw(rgb)), ref.prepare(_chw(scene.desired))
    xi = ref.refine(a, b, rho, np.ones(GRID, np.float32), np.zeros(6), scene.focal)
    t_err = np.linalg.norm(xi[:3] - truth[:3]) / np.linalg.norm(truth[:3])
    assert t_err < 0.3, (xi, truth)  # no motion would be 1.0
    if np.linalg.norm(truth[3:]) > 1e-3:
        assert np.linalg.norm(xi[3:] - truth[3:]) / np.linalg.norm(truth[3:]) < 0.3, (xi, truth)


def test_a_pure_rotation_stays_a_rotation(scene):
    rgb, rho, truth = scene.pair(_motion((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
    ref = DirectRefiner(iterations=10)
    a, b = ref.prepare(_chw(rgb)), ref.prepare(_chw(scene.desired))
    xi = ref.refine(a, b, rho, np.ones(GRID, np.float32), np.zeros(6), scene.focal)
    # a sideways translation of θ·Z moves the image as a turn by θ does: the two differ only by
    # parallax, so what is asked is a small fraction of that (3.5 mm of 33 mm here, with the
    # rendered depth: the views' own ambiguity, not the refinement's)
    equivalent = np.deg2rad(1.0) / np.median(rho[rho > 0])
    assert np.linalg.norm(xi[:3]) < 0.2 * equivalent, (xi, equivalent)
    assert np.linalg.norm(xi[3:] - truth[3:]) < 0.15 * np.linalg.norm(truth[3:]), (xi, truth)


def test_identical_images_stay_at_zero_and_a_bad_start_is_not_made_worse(scene):
    ref = DirectRefiner(iterations=5)
    b = ref.prepare(_chw(scene.desired))
    rgb, rho, _ = scene.pair(np.eye(4))
    assert np.array_equal(rgb, scene.desired)
    xi = ref.refine(b, b, rho, np.ones(GRID, np.float32), np.zeros(6), scene.focal)
    assert np.abs(xi).max() < 1e-6
    # no refinement (iterations 0) returns the estimate itself
    start = np.array([0.01, 0, 0, 0, 0, 0.0])
    assert DirectRefiner().refine(b, b, rho, np.ones(GRID, np.float32), start, scene.focal) is start


def test_flow_mode_brings_the_flow_to_the_rigid_flow(scene):
    from vs_lightning.models.onnx_estimator import _point_flow

    rgb, rho, truth = scene.pair(_motion((10.0, 0.0, 5.0), (0.0, 0.3, 0.0)))
    ref = DirectRefiner(iterations=5, mode="flow")
    a, b = ref.prepare(_chw(rgb)), ref.prepare(_chw(scene.desired))
    h, w = GRID
    cell = W / w
    u = (np.arange(w) + 0.5) * cell - 0.5 - (W - 1) / 2.0
    v = (np.arange(h) + 0.5) * cell - 0.5 - (H - 1) / 2.0
    uu, vv = np.meshgrid(u, v)
    xy1 = np.stack([uu.ravel() / scene.focal, vv.ravel() / scene.focal, np.ones(uu.size)], axis=1)
    true_flow = _point_flow(xy1, rho.reshape(1, -1).astype(np.float64), truth[None])[0]  # (N, 2) normalised
    true_flow = (true_flow * scene.focal / cell).T.reshape(2, h, w)
    zero = np.zeros((2, h, w), np.float32)
    got = ref.refine_flow(a, b, zero)
    valid = rho > 0
    before = np.median(np.linalg.norm(true_flow, axis=0)[valid])
    after = np.median(np.linalg.norm(got - true_flow, axis=0)[valid])
    assert after < 0.4 * before, (before, after)


def test_settings_are_checked_with_the_setting_named():
    assert DirectRefiner.from_settings(None, "controller.photometric").iterations == 0
    assert DirectRefiner.from_settings({"iterations": 3, "mode": "flow"}, "x").mode == "flow"
    with pytest.raises(VSLightningError, match=r"controller\.photometric: unknown setting\(s\) iters"):
        DirectRefiner.from_settings({"iters": 3}, "controller.photometric")
    with pytest.raises(VSLightningError, match=r"controller\.photometric: iterations must be a whole number"):
        DirectRefiner.from_settings({"iterations": 2.5}, "controller.photometric")
    with pytest.raises(VSLightningError, match=r"photometric: mode must be one of pose, flow"):
        DirectRefiner.from_settings({"mode": "pixels"}, "photometric")
    with pytest.raises(VSLightningError, match=r"sigma_px must be > 0"):
        DirectRefiner.from_settings({"sigma_px": 0}, "photometric")


def test_both_backends_refine_alike_and_the_goal_stays_the_goal(capsys):
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator
    from vs_lightning.servo.controllers import CNNController

    est = OnnxPoseEstimator.from_checkpoint(SHIPPED)
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8), (0, 0), 2.0)
    shifted = np.roll(img, 1, axis=1)
    plain = est.predict_pose(shifted, img)
    est.direct = DirectRefiner(iterations=5)
    refined = est.predict_pose(shifted, img)
    assert np.isfinite(refined).all() and not np.allclose(plain, refined)
    assert np.abs(est.predict_pose(img, img)[:3]).max() < 1e-5  # the goal stays the goal (float32 arithmetic)
    # the eager network refines the same way: the same pose as the ONNX graphs' to float rounding
    from vs_lightning.models.estimator import PoseEstimator

    eager = PoseEstimator.from_checkpoint(SHIPPED)
    eager.direct = DirectRefiner(iterations=5)
    np.testing.assert_allclose(eager.predict_pose(shifted, img), refined, atol=2e-5)
    ctrl = CNNController(ckpt="shipped", backend="torch", photometric={"iterations": 5})
    assert ctrl.photometric_applied and ctrl.estimator.direct.iterations == 5
    assert "controller.photometric: not applied" not in capsys.readouterr().err
    assert CNNController(ckpt="shipped", photometric={"iterations": 5}).photometric_applied
    with pytest.raises(VSLightningError, match=r"controller\.photometric: max_pixels must be a whole number"):
        CNNController(ckpt="shipped", photometric={"iterations": 5, "max_pixels": 10})


def test_the_pipeline_reports_the_controllers_refinement():
    """params.yaml's diagnose.photometric_iterations (the report's "servo loop's estimator") is the
    CNN controller's own setting, and the Python default is the config's."""
    import yaml

    from vs_lightning.servo.controllers import PHOTOMETRIC_DEFAULT, TRACKING_FIELDS

    root = Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    cnn = yaml.safe_load((root / "conf" / "controller" / "cnn.yaml").read_text())
    assert params["diagnose"]["photometric_iterations"] == cnn["photometric"]["iterations"]
    assert PHOTOMETRIC_DEFAULT["iterations"] == cnn["photometric"]["iterations"]
    defaults = DirectRefiner()
    for key, value in cnn["photometric"].items():
        if key != "iterations":
            assert getattr(defaults, key) == value, key  # the yaml shows the refiner's own defaults
    assert cnn["tracking"] == TRACKING_FIELDS  # the controller's tracking: the Python defaults are the config's


def test_tracked_steps_refine_from_the_last_estimate_only_near_the_goal(scene, capsys):
    """controller.tracking: near the goal the network runs every N-th step and the refinement alone,
    from the last estimate with the last network run's maps, measures the steps between; far from
    the goal every step is the network's; a new desired image starts over."""
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator
    from vs_lightning.servo.controllers import TRACKING_FIELDS, CNNController, NetworkPose
    from vs_lightning.servo.features import Observation

    est = OnnxPoseEstimator.from_checkpoint(SHIPPED)
    est.direct = DirectRefiner(iterations=5)
    est.set_desired(scene.desired)
    with pytest.raises(VSLightningError, match="no refined estimate of this desired image yet"):
        est.track_pose(scene.desired)
    feature = NetworkPose(est, network_every=3, within_m=0.02, within_rad=np.radians(2.0))
    feature.set_desired(Observation(scene.desired))
    tracked, references = [], []
    for t_mm in (12.0, 8.0, 5.0, 3.0, 2.0):  # a camera closing in on the goal along x
        rgb, _, xi = scene.pair(_motion((t_mm, 0.0, 0.0), (0.0, 0.0, 0.0)))
        m = feature.measure(Observation(rgb))
        tracked.append(m.info["tracked"])
        references.append(est.last_maps.reference)
        # every step, tracked or not, measures the motion to within half its size and the 1 mm the
        # network's own estimate is off by here too (a tracked step starts where the last one ended)
        assert np.linalg.norm(m.error[:3] - xi[:3]) < (0.5 * t_mm + 1.0) / 1000, (t_mm, m.error[:3], xi[:3])
    assert tracked == [False, True, True, False, True]
    # the symmetric network's desired-image maps are the tracked steps' reference: made at the first
    # tracked step after a network run, kept for the next, made again after the next run
    assert est.last_maps.desired_inv_depth is not None
    assert references[0] is None and references[1] is not None and references[2] is references[1]
    assert references[4] is not None and references[4] is not references[1]
    feature.set_desired(Observation(scene.desired))  # a new episode: the network first
    far = [feature.measure(Observation(scene.pair(_motion((0.0, 60.0, 30.0), (0.0, 0.0, 0.0)))[0])).info["tracked"]
           for _ in range(2)]
    assert far == [False, False]  # 67 mm away: outside within_m, the network every time

    # settings: one clear error each; without a refinement tracking is not applied, and says so
    for bad, match in (({"network_every": 0}, r"network_every=0: expected a whole number >= 1"),
                       ({"every": 2}, r"unknown setting\(s\) every"),
                       ({"within_mm": -1.0}, r"within_mm=-1.0: expected a number > 0")):
        with pytest.raises(VSLightningError, match=match):
            CNNController(ckpt="shipped", tracking=bad)
    capsys.readouterr()
    plain = CNNController(ckpt="shipped", photometric={"iterations": 0}, tracking={"network_every": 2})
    assert plain.tracking["network_every"] == 1 and "tracking" not in capsys.readouterr().err  # off with it
    flow = CNNController(ckpt="shipped", photometric={"iterations": 5, "mode": "flow"}, tracking={"network_every": 2})
    assert flow.tracking["network_every"] == 1
    assert "controller.tracking: not applied (it needs controller.photometric.mode=pose" in capsys.readouterr().err
    assert CNNController(ckpt="shipped", tracking={"network_every": 2}).feature.network_every == 2
    assert CNNController(ckpt="shipped").feature.network_every == TRACKING_FIELDS["network_every"]


def test_inverse_xi_inverts_the_transform():
    from vs_lightning.geometry import pose_to_matrix
    from vs_lightning.models.direct import inverse_xi, pose_of_xi

    xi = np.array([0.03, -0.01, 0.02, 0.05, -0.1, 0.2])
    T = pose_to_matrix(pose_of_xi(xi)[None])[0]
    T_inv = pose_to_matrix(pose_of_xi(inverse_xi(xi))[None])[0]
    np.testing.assert_allclose(T @ T_inv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(inverse_xi(inverse_xi(xi)), xi, atol=1e-12)


def test_the_cnn_controllers_python_defaults_are_its_configs():
    """`CNNController(ckpt=...)` from Python (the benchmarks' scripts, a user's code) is the
    controller `evaluate.py controller=cnn` runs: every setting of conf/controller/cnn.yaml is the
    constructor's default (before 2026-12-22 gain and the stop rule were older values)."""
    import inspect

    import yaml

    from vs_lightning.servo.controllers import CNNController
    from vs_lightning.servo.motion_scale import MotionScale

    root = Path(__file__).resolve().parents[1]
    cnn = yaml.safe_load((root / "conf" / "controller" / "cnn.yaml").read_text())
    params = inspect.signature(CNNController.__init__).parameters
    groups = {"photometric", "tracking", "motion_scale", "keyframe_depth"}
    for key, value in cnn.items():
        if key in ("_target_", "name", "pipeline_ckpt") or key in groups:
            continue  # the groups: their own tests (above, test_keyframe_depth.py); pipeline_ckpt: a path
        assert key in params, key
        assert params[key].default == value, (key, params[key].default, value)
    scale = MotionScale.from_settings(None, "controller.motion_scale")
    for key, value in cnn["motion_scale"].items():
        got = getattr(scale, key)
        assert (list(got) if isinstance(got, tuple) else got) == value, key
