"""Depth from the loop's own baseline (vs_lightning.servo.keyframe_depth): the triangulation, the
per-view scale, the keyframes the loop keeps by odometry, a real servo episode and the diagnostic's
keyframe mode through its CLI."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import make_transform, se3_exp
from vs_lightning.servo.keyframe_depth import (KeyframeDepth, apply_ratio, depth_scale, keyframe_ratio,
                                               photometric_ratio, triangulated_inverse_depth)

ROOT = Path(__file__).resolve().parents[1]
GRID = np.stack(np.meshgrid(np.arange(6) * 8.0 - 20.0, np.arange(4) * 8.0 - 12.0), 0)  # (2, h, w) pixels
FOCAL, CELL = 100.0, (8.0, 8.0)
SOLVER = {"grid_uv": GRID, "focal": FOCAL, "cell": CELL}


def flow_of(rho, xi):
    """The first-order flow (map cells) a camera motion ``xi`` makes of points at inverse depth ``rho``."""
    x, y = GRID / FOCAL
    v, w = xi[:3], xi[3:]
    return np.stack([rho * (-v[0] + x * v[2]) + x * y * w[0] - (1 + x * x) * w[1] + y * w[2],
                     rho * (-v[1] + y * v[2]) + (1 + y * y) * w[0] - x * y * w[1] - x * w[2]]) * FOCAL / CELL[0]


def test_the_triangulation_recovers_the_inverse_depth_that_made_the_flow():
    rho = np.linspace(0.2, 1.5, 24).reshape(4, 6)
    xi = np.array([0.01, -0.02, 0.005, 0.001, -0.002, 0.0005])
    got, sens = triangulated_inverse_depth(flow_of(rho, xi), xi, GRID, FOCAL, CELL)
    assert got.shape == (4, 6) and np.allclose(got, rho, atol=1e-5)
    # sensitivity: the pixels one unit of inverse depth moves a cell by — along z it vanishes at the epipole
    _, sens_z = triangulated_inverse_depth(np.zeros((2, 4, 6)), np.array([0, 0, 0.02, 0, 0, 0.0]), GRID, FOCAL, CELL)
    r = np.hypot(*GRID)
    assert np.allclose(sens_z, 0.02 * r, atol=1e-5) and sens.min() > 0


def test_the_views_scale_is_a_robust_weighted_median():
    rng = np.random.default_rng(0)
    net = rng.uniform(0.3, 1.0, (4, 6)).astype(np.float32)
    tri = (2.0 * net * np.exp(rng.normal(0, 0.05, net.shape))).astype(np.float32)
    tri[0, :3] = 50.0  # wrong matches
    conf, sens = np.ones_like(net), np.full_like(net, 2.0)
    assert depth_scale(tri, net, conf, sens) == pytest.approx(2.0, rel=0.08)
    sens[:, :5] = 0.1  # only 4 observed cells: no scale to tell
    assert depth_scale(tri, net, conf, sens) is None


def test_the_ratio_rescales_the_current_cells_and_the_desired_ones_where_the_flow_puts_them():
    rho_true = np.full((4, 6), 0.8)
    xi_ck = np.array([0.03, 0.0, 0.0, 0.0, 0.0, 0.0])  # a sideways baseline: every cell observed
    net = np.full((4, 6), 0.4, np.float32)  # the network's depth: twice too far
    flow = flow_of(rho_true, xi_ck)
    flow[:, 1, 2] *= -1.0  # one wrong match: a depth behind the camera
    ratio, scale = keyframe_ratio(flow, xi_ck, net, np.ones_like(net), SOLVER)
    assert scale == pytest.approx(2.0, rel=1e-4) and np.allclose(ratio, 2.0, atol=1e-4)  # that cell: the view's
    # row 1 (the desired image's cells) reads the ratio where its flow lands in the current image
    ratio = np.tile(np.arange(1, 7, dtype=np.float32), (4, 1))  # 1 … 6 along x
    flow = np.zeros((2, 2, 4, 6), np.float32)
    flow[1, 0] = 1.0  # each desired cell is one cell to the right in the current image
    rho = np.ones((2, 1, 4, 6), np.float32)
    _, out, _ = apply_ratio((flow, rho, np.ones_like(rho)), ratio, 9.0)
    assert np.allclose(out[0, 0], ratio) and np.allclose(out[1, 0, :, :5], ratio[:, 1:])
    assert np.allclose(out[1, 0, :, 5], 9.0)  # off the image: the view's scale
    assert np.allclose(rho, 1.0)  # the matcher's maps are not written to
    _, out, _ = apply_ratio((flow, rho, np.ones_like(rho)), ratio, 9.0, desired=False)
    assert np.allclose(out[0, 0], ratio) and np.allclose(out[1, 0], 1.0)  # the desired image's: the network's


def test_the_photometric_ratio_finds_the_depth_scale_of_a_real_render():
    # a real SAPIEN render of a held-out scene and the view 30 mm to its right, the render's own
    # inverse depth halved / kept / doubled: each block's scale undoes it; no motion tells nothing
    import cv2

    from types import SimpleNamespace

    from vs_lightning.geometry import matrix_to_axis_angle, relative_pose
    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.servo.contraction import view_rng
    from vs_lightning.servo.episodes import sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    renderer, info = build_scene(builtin_kind("office"), "office", SimpleNamespace(width=160, height=120, fovy_deg=60.0))
    T_a, _ = sample_desired(info, renderer, view_rng(1, "office", 0))
    T_b = T_a @ make_transform(np.eye(3), np.array([0.03, 0.0, 0.0]))
    (a, depth), (b, _) = renderer.render(T_a), renderer.render(T_b)
    refiner = DirectRefiner(iterations=5)
    pa, pb = (refiner.prepare(im.transpose(2, 0, 1).astype(np.float32) / 255.0) for im in (a, b))
    z = cv2.resize(depth, (40, 30), interpolation=cv2.INTER_AREA)
    rho = np.where(z > 0, 1.0 / np.maximum(z, 1e-6), 0.0).astype(np.float32)
    T = relative_pose(T_a, T_b)
    xi = np.concatenate([T[:3, 3], matrix_to_axis_angle(T[None, :3, :3])[0]])
    focal = 60.0 / np.tan(np.radians(30.0))  # the camera's, in pixels (fovy 60° over 120 rows)
    for k in (0.3, 0.5, 1.0, 2.0):  # 0.3: off by 3.3×, measured within the clip of 4 (not with 3)
        ratio, scale = photometric_ratio(refiner, pa, pb, rho * k, np.ones_like(rho), xi, focal)
        assert ratio.shape == (30, 40) and scale == pytest.approx(1.0 / k, rel=0.15)
        assert np.all(np.abs(np.log(ratio * k)) < np.log(1.35))
    # a depth off by more than the clip (4): no located minimum, not a measurement (left alone)
    assert photometric_ratio(refiner, pa, pb, rho * 0.2, np.ones_like(rho), xi, focal) is None
    assert photometric_ratio(refiner, pa, pa, rho, np.ones_like(rho), np.zeros(6), focal) is None


def test_the_scales_keep_their_spacing_and_the_measurement_its_own_pixel_budget(monkeypatch):
    import vs_lightning.servo.keyframe_depth as kd_module
    from types import SimpleNamespace

    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.servo.keyframe_depth import Keyframe, scale_steps

    # odd (s = 1, the network's own depth, is tried) at a factor ≈ 1.147 apart, whatever the clip
    assert [scale_steps(c) for c in (3.0, 4.0, 2.0)] == [17, 21, 11]
    for clip in (3.0, 4.0, 5.0):
        spacing = 2 * np.log(clip) / (scale_steps(clip) - 1)
        assert abs(spacing - np.log(3.0) / 8) < 0.02
    seen = []
    monkeypatch.setattr(kd_module, "photometric_ratio", lambda refiner, *a: seen.append((refiner, a[-1])))
    estimator = SimpleNamespace(direct=DirectRefiner(iterations=5, max_pixels=4000), meta={"solver": {"focal": 80.0}})
    maps = (None, np.ones((1, 1, 3, 4)), np.ones((1, 1, 3, 4)))
    key = Keyframe(None, make_transform(np.eye(3), np.array([0.03, 0.0, 0.0])))
    for budget, used in ((6000, 6000), (None, 4000)):
        kd = KeyframeDepth(max_pixels=budget, clip=4.0)
        kd.ratio(maps, None, estimator, key, prepared=object())
        assert seen[-1][0].max_pixels == used and seen[-1][0].iterations == 5 and seen[-1][1] == 4.0
    assert estimator.direct.max_pixels == 4000  # the refinement's own budget is not touched
    assert KeyframeDepth(max_pixels=6000.0).max_pixels == 6000  # YAML's 6000.0 is a whole number


def test_the_desired_images_depth_is_rescaled_only_when_asked(monkeypatch):
    # KeyframeDepth.correct with a measured ratio of 2: row 0 always, row 1 (the desired image's) only with desired
    import vs_lightning.servo.keyframe_depth as kd_module
    from types import SimpleNamespace

    from vs_lightning.servo.keyframe_depth import Keyframe

    monkeypatch.setattr(kd_module, "photometric_ratio", lambda *a, **k: (np.full((3, 4), 2.0, np.float32), 2.0))
    estimator = SimpleNamespace(direct=SimpleNamespace(max_pixels=4000, prepare=lambda x: object()),
                                meta={"solver": {"focal": 80.0}})
    maps = (np.zeros((2, 2, 3, 4), np.float32), np.ones((2, 1, 3, 4), np.float32), np.ones((2, 1, 3, 4), np.float32))
    for desired, row1 in ((True, 2.0), (False, 1.0)):
        kd = KeyframeDepth(desired=desired, max_pixels=None)
        kd.frames = [Keyframe(object(), make_transform(np.eye(3), np.array([0.03, 0.0, 0.0])))]
        _, rho, _ = kd.correct(maps, np.zeros((1, 3, 8, 8), np.float32), estimator)
        assert np.allclose(rho[0, 0], 2.0) and np.allclose(rho[1, 0], row1), desired


def test_keyframes_are_kept_and_chosen_by_odometry():
    kd = KeyframeDepth(enabled=True, baseline_mm=20.0, spacing_mm=5.0)
    assert kd.keyframe() is None
    step = make_transform(np.eye(3), np.array([0.0, 0.0, 0.0042]))  # 4.2 mm forward per iteration
    for _ in range(6):
        kd.frames.append(type("K", (), {})())  # stand-ins: only their poses are read here
        kd.frames[-1].T_o_c = kd.T_o_c.copy()
        kd.moved(step)
    # the camera is 25.2 mm from the first frame, 21 from the second, 16.8 from the third: the second
    assert np.isclose(kd.T_o_c[2, 3], 0.0252) and kd.keyframe() is kd.frames[1]
    kd.moved(se3_exp(np.array([0.0, 0, 0, 0.01, 0, 0])))  # a rotation adds no baseline
    assert kd.keyframe() is kd.frames[1]
    kd.reset()
    assert kd.frames == [] and np.allclose(kd.T_o_c, np.eye(4)) and kd.scale is None


@pytest.mark.parametrize("bad, match", [({"baseline_mm": 0}, "baseline_mm=0"), ({"clip": 1.0}, "clip=1.0"),
                                        ({"enabled": "yes"}, "enabled='yes'"), ({"baseline": 20}, "unknown"),
                                        ({"method": "stereo"}, "method='stereo'"), ({"blocks": [3]}, "blocks="),
                                        ({"max_pixels": 10}, "max_pixels=10"), ({"max_pixels": 4000.5}, "max_pixels=4000.5"),
                                        ({"clip": float("inf")}, "clip=inf"),
                                        ({"desired": "no"}, "desired='no'")])
def test_bad_settings_are_one_line_errors_naming_the_setting(bad, match):
    with pytest.raises(VSLightningError, match=match):
        KeyframeDepth.from_settings(bad)


def test_the_cnn_controller_with_keyframe_depth_servos_a_training_family_episode():
    # a real servo episode: the shipped network in a training-family scene, the runner telling the
    # controller its motion; keyframes are kept and measured against (both methods), and the loop converges
    from vs_lightning.servo.controllers import CNNController
    from vs_lightning.servo.onpolicy import rollouts

    for method in ("photometric",):  # the flow method's measurement: the unit tests above
        ctrl = CNNController(ckpt="shipped", keyframe_depth={"enabled": True, "method": method})
        kd = ctrl.estimator.keyframes
        assert ctrl.keyframe_depth_applied and kd is not None and kd.method == method
        (run,) = rollouts(ctrl, n_scenes=1, episodes_per_scene=1, max_iterations=30)
        t = run.result.traces["t_err_mm"]
        assert kd.kept >= 2 and kd.measurements >= 1 and kd.scale is not None and kd.scale != 1.0
        assert t[-1] < 0.2 * t[0]
    assert CNNController(ckpt="shipped", keyframe_depth={"enabled": False}).estimator.keyframes is None
    assert CNNController(ckpt="shipped").estimator.keyframes.method == "photometric"  # on by default


def test_the_diagnostics_keyframe_mode_through_its_cli(tmp_path):
    out = tmp_path / "diag"
    run = [sys.executable, str(ROOT / "diagnose.py"), "ckpt=shipped", "backend=onnx", "photometric.iterations=5",
           "scenes=[office]", "views_per_scene=1", "progress=false"]
    p = subprocess.run([*run, "keyframe_mm=30", "+keyframe_depth.clip=3", f"out_dir={out}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    data = json.loads((out / "contraction.json").read_text())
    assert data["meta"]["keyframe_mm"] == 30.0 and data["translation"]["5mm"]["n"] == 1
    # any other keyframe setting through the CLI, and the run records every one it used
    assert data["meta"]["keyframe_depth"]["clip"] == 3 and data["meta"]["keyframe_depth"]["max_pixels"] == 6000
    # every translated, mixed and goal pair had its keyframe (a frame placed at exactly keyframe_mm is one)
    assert data["meta"]["keyframe_pairs"] == 8 and data["meta"]["keyframe_pairs_rescaled"] >= 6
    assert all(np.isfinite(data["translation"][k]["ratio_median"]) for k in data["translation"])
    assert (out / "samples.csv").read_text().count("\noffice,0,same,translation,") == 6
    p = subprocess.run([*run, "keyframe_mm=-1", f"out_dir={tmp_path}/bad"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "expected a distance in mm >= 0" in lines[0], p.stderr
    from vs_lightning.servo.contraction import make_estimator

    with pytest.raises(VSLightningError, match="needs backend=onnx"):
        make_estimator("cnn", "shipped", backend="torch", keyframe_mm=20.0)


def test_the_config_the_python_defaults_and_the_pipelines_diagnostic_agree():
    """conf/controller/cnn.yaml's keyframe_depth is KEYFRAME_FIELDS, and the pipeline's diagnostic
    of the loop's estimator (params.yaml diagnose.keyframe_mm) uses the controller's baseline."""
    import yaml

    from vs_lightning.servo.keyframe_depth import KEYFRAME_FIELDS

    cnn = yaml.safe_load((ROOT / "conf" / "controller" / "cnn.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert cnn["keyframe_depth"] == KEYFRAME_FIELDS
    assert params["diagnose"]["keyframe_mm"] == cnn["keyframe_depth"]["baseline_mm"]
    kd = KeyframeDepth.from_settings(None)
    assert all(getattr(kd, k) == (tuple(v) if isinstance(v, list) else v) for k, v in KEYFRAME_FIELDS.items())


def test_the_cnn_config_instantiates_with_its_keyframes():
    # Hydra hands the settings over as DictConfig / ListConfig (blocks), as evaluate.py does
    from hydra import compose, initialize_config_dir

    from vs_lightning.servo.evaluate import make_controller

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name="evaluate", overrides=["controller=cnn", "controller.ckpt=shipped"])
    ctrl = make_controller(cfg.controller)
    kd = ctrl.estimator.keyframes
    assert ctrl.keyframe_depth_applied and kd.blocks == (3, 4) and kd.method == "photometric"
