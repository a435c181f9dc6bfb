"""Classical servo peers (pnp, photometric, flow_ibvs): laws, conventions, convergence, failure modes.

Renderers are module-scoped (SAPIEN compiles its pipelines once per process, ≈ 9 s on lavapipe).
Camera: 160×120, 60° vertical field of view (the benchmark's default size).
"""
from __future__ import annotations

import numpy as np
import pytest

from vs_lightning.camera import point_interaction_matrix
from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import axis_angle_to_matrix, make_transform, relative_pose, rotation_angle, se3_exp
from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_IMAGES, NEEDS_INTRINSICS, Observation
from vs_lightning.servo.classical.flow_ibvs import FlowIBVSController
from vs_lightning.servo.classical.interaction import luminance_interaction_matrix
from vs_lightning.servo.classical.photometric import PhotometricController
from vs_lightning.servo.classical.pnp import PnPController
from vs_lightning.servo.episodes import Episode, make_episodes
from vs_lightning.servo.robots import FreeFlyer
from vs_lightning.servo.runner import run_episode

W, H, FOVY = 160, 120, 60.0
CLASSICAL_CONTROLLERS = {c.name: c for c in (PnPController, PhotometricController, FlowIBVSController)}


def _scene(name: str):
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.vssd import BACKGROUND, build_vssd_scene

    r = Renderer(PinholeCamera.from_fov(W, H, FOVY, 0.05, 60.0), background=BACKGROUND.get(name))
    return r, build_vssd_scene(name, r)


@pytest.fixture(scope="module")
def objects():
    r, info = _scene("objects")
    return r, info, make_episodes(info, r, "easy", 10, seed=0)


@pytest.fixture(scope="module")
def kitchen():
    r, info = _scene("kitchen")
    return r, info, make_episodes(info, r, "easy", 2, seed=0)


def _observe(r, T):
    rgb, depth = r.render(T)
    return Observation(rgb=rgb, depth=depth, K=r.K)


# ------------------------------------------------------------------ no renderer
def test_point_interaction_matrix_matches_finite_differences(rng):
    X = rng.uniform([-1, -1, 1.5], [1, 1, 4], size=(20, 3))
    xi = rng.normal(size=6) * np.array([0.01] * 3 + [0.005] * 3)
    x, y, Z = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2], X[:, 2]
    L = point_interaction_matrix(x, y, 1.0 / Z)

    def proj(t):  # the camera moves by T ← T·exp(ξ t): a fixed point seen from the new camera
        T = np.linalg.inv(se3_exp(xi * t))
        P = X @ T[:3, :3].T + T[:3, 3]
        return P[:, :2] / P[:, 2:]

    h = 1e-4
    numeric = (proj(h) - proj(-h)) / (2 * h)
    np.testing.assert_allclose(L @ xi, numeric, rtol=1e-5, atol=1e-9)


def test_luminance_interaction_matrix_is_brightness_constancy(rng):
    n = 50
    x, y, Z = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.4, 0.4, n), rng.uniform(1, 3, n)
    Ix, Iy = rng.normal(size=n), rng.normal(size=n)
    xi = rng.normal(size=6)
    L = point_interaction_matrix(x, y, 1.0 / Z)
    dI = -(Ix * (L[:, 0] @ xi) + Iy * (L[:, 1] @ xi))  # İ = −∇I·ẋ
    np.testing.assert_allclose(luminance_interaction_matrix(Ix, Iy, x, y, Z) @ xi, dI, rtol=1e-12)


def test_declared_needs_and_names():
    for name, cls in CLASSICAL_CONTROLLERS.items():
        assert cls.needs == frozenset({NEEDS_IMAGES, NEEDS_INTRINSICS, NEEDS_DEPTH})


@pytest.mark.parametrize("make", [
    lambda: PnPController(detector="surf"),
    lambda: PnPController(min_inliers=3),
    lambda: PnPController(gain=0.0),
    lambda: PhotometricController(levels=[[0, 1.0]]),
    lambda: PhotometricController(gradient="current"),
    lambda: FlowIBVSController(flow="raft"),
    lambda: FlowIBVSController(dis_preset="slow"),
])
def test_bad_arguments_raise_clear_errors(make):
    with pytest.raises(VSLightningError, match="controller\\."):
        make()


def test_textureless_desired_view_fails_at_reset():
    flat = Observation(rgb=np.full((H, W, 3), 128, np.uint8), depth=np.full((H, W), 2.0, np.float32),
                       K=np.array([[103.9, 0, 79.5], [0, 103.9, 59.5], [0, 0, 1.0]]))
    for cls, match in ((PnPController, "pnp: only"), (PhotometricController, "photometric: .*textureless"),
                       (FlowIBVSController, "flow_ibvs: .*textureless")):
        with pytest.raises(VSLightningError, match=match):
            cls().reset(flat)


def test_missing_depth_is_a_clear_error():
    obs = Observation(rgb=np.zeros((H, W, 3), np.uint8), K=np.eye(3))
    with pytest.raises(VSLightningError, match="needs the image, the intrinsics K and the depth"):
        PnPController().reset(obs)


# ------------------------------------------------------------------ rendered
def test_pnp_estimate_is_T_c_cs(objects):
    r, _, eps = objects
    ep = eps[0]
    c = PnPController()
    c.reset(_observe(r, ep.T_w_cs))
    est = c.estimate(_observe(r, ep.T_w_c0))
    gt = relative_pose(ep.T_w_c0, ep.T_w_cs)  # desired camera in the current frame
    # the PBVS feature of the PnP pose: e = (t, θu) of T_c_cs, no interaction matrix (L ≈ −I)
    assert est.error is not None and est.L is None and est.info["inliers"] >= 20
    t, R = est.error[:3], axis_angle_to_matrix(est.error[3:])
    assert np.linalg.norm(t - gt[:3, 3]) < 0.2 * np.linalg.norm(gt[:3, 3])
    assert np.degrees(rotation_angle(R @ gt[:3, :3].T)) < 1.0


def test_pnp_no_estimate_means_zero_twist_then_fails_fast(objects):
    r, _, eps = objects
    c = PnPController(max_failures=3)
    c.reset(_observe(r, eps[0].T_w_cs))
    blank = Observation(rgb=np.zeros((H, W, 3), np.uint8), depth=np.zeros((H, W), np.float32), K=r.K)
    for k in (1, 2):
        out = c.control(c.estimate(blank))
        assert np.all(out.twist == 0) and not out.converged and out.info["failures"] == k
    with pytest.raises(VSLightningError, match="pnp: fewer than 8 inliers .* for 3 iterations"):
        c.control(c.estimate(blank))


def _success_rate(r, info, eps, make):
    res = [run_episode(r, info, ep, make(), FreeFlyer(), record_images=False) for ep in eps]
    return np.mean([x.success for x in res]), res


@pytest.mark.parametrize("name", ["pnp", "flow_ibvs"])
def test_easy_success_rate_on_objects(objects, name):
    r, info, eps = objects
    rate, res = _success_rate(r, info, eps, CLASSICAL_CONTROLLERS[name])
    failures = [(x.index, x.failure, round(x.final_translation_mm, 1)) for x in res if not x.success]
    assert rate >= 0.9, failures
    assert np.mean([x.iterations for x in res]) <= 60
    assert sum(x.converged for x in res) >= 9  # the controllers' own stop tests fire


def test_photometric_converges_on_small_displacement(objects):
    r, info, eps = objects
    base = eps[1]
    axis, direction = np.array([0.3, -1.0, 0.5]), np.array([0.6, -0.5, 0.6])  # 2 cm and 1°, fixed
    D = make_transform(axis_angle_to_matrix(axis / np.linalg.norm(axis) * np.radians(1.0)),
                       direction / np.linalg.norm(direction) * 0.02)
    ep = Episode(info.name, 0, "hand", 0, base.T_w_cs, base.T_w_cs @ D, base.desired_distance)
    res = run_episode(r, info, ep, PhotometricController(), FreeFlyer(), record_images=False)
    assert abs(res.initial_translation_mm - 20.0) < 0.5 and abs(res.initial_rotation_deg - 1.0) < 1e-6
    assert res.converged and res.success and res.precise, (res.failure, res.final_translation_mm)
    assert res.iterations <= 100
    assert res.traces["photometric"][-1] < 0.2 * res.traces["photometric"][0]


@pytest.mark.parametrize("name", ["pnp", "photometric", "flow_ibvs"])
def test_textureless_kitchen_ends_without_crash(kitchen, name):
    r, info, eps = kitchen
    for ep in eps:
        res = run_episode(r, info, ep, CLASSICAL_CONTROLLERS[name](), FreeFlyer(), record_images=False)
        # it ended one way or the other: the stop test held, or a failure with its reason
        assert res.converged or res.success or res.failure, res.row()
        # a failure must carry its reason (the project's error), not an incidental crash
        assert not res.failure.startswith("unexpected error") and not res.error_traceback, res.failure
        if res.failure.startswith("controller error"):
            assert name in res.failure, res.failure
        assert res.failure != "non-finite command"
