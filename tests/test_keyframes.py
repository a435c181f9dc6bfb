"""Depth from the loop's own baseline (vs_lightning.servo.cnn.keyframes): the photometric depth
scale of a real render, the ratio's use, the keyframes the loop keeps by odometry, a real servo
episode and the diagnostic's keyframe mode through its CLI."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import make_transform, se3_exp
from vs_lightning.servo.cnn.keyframes import KeyframeDepth, apply_ratio, photometric_ratio

ROOT = Path(__file__).resolve().parents[1]
def test_the_ratio_rescales_the_current_cells_and_the_desired_ones_where_the_flow_puts_them():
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
    import vs_lightning.servo.cnn.keyframes as kd_module
    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.servo.cnn.keyframes import Keyframe, scale_steps

    # odd (s = 1, the network's own depth, is tried) at a factor ≈ 1.147 apart, whatever the clip
    assert [scale_steps(c) for c in (3.0, 4.0, 2.0)] == [17, 21, 11]
    for clip in (3.0, 4.0, 5.0):
        spacing = 2 * np.log(clip) / (scale_steps(clip) - 1)
        assert abs(spacing - np.log(3.0) / 8) < 0.02
    seen = []
    monkeypatch.setattr(kd_module, "photometric_ratio", lambda refiner, *a: seen.append((refiner, a[-1])))
    refiner = DirectRefiner(iterations=5, max_pixels=4000)
    maps = (None, np.ones((1, 1, 3, 4)), np.ones((1, 1, 3, 4)))
    for budget, used in ((6000, 6000), (None, 4000)):
        kd = KeyframeDepth(max_pixels=budget, clip=4.0)
        kd.frames = [Keyframe(object(), make_transform(np.eye(3), np.array([0.03, 0.0, 0.0])))]
        kd.correct(maps, object(), refiner, 80.0)
        assert seen[-1][0].max_pixels == used and seen[-1][0].iterations == 5 and seen[-1][1] == 4.0  # exact: the setting handed on
    assert refiner.max_pixels == 4000  # the refinement's own budget is not touched


def test_the_desired_images_depth_is_rescaled_only_when_asked(monkeypatch):
    # KeyframeDepth.correct with a measured ratio of 2: row 0 always, row 1 (the desired image's) only with desired
    import vs_lightning.servo.cnn.keyframes as kd_module
    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.servo.cnn.keyframes import Keyframe

    monkeypatch.setattr(kd_module, "photometric_ratio", lambda *a, **k: (np.full((3, 4), 2.0, np.float32), 2.0))
    maps = (np.zeros((2, 2, 3, 4), np.float32), np.ones((2, 1, 3, 4), np.float32), np.ones((2, 1, 3, 4), np.float32))
    for desired, row1 in ((True, 2.0), (False, 1.0)):
        kd = KeyframeDepth(desired=desired, max_pixels=None)
        kd.frames = [Keyframe(object(), make_transform(np.eye(3), np.array([0.03, 0.0, 0.0])))]
        _, rho, _ = kd.correct(maps, object(), DirectRefiner(), 80.0)
        assert np.allclose(rho[0, 0], 2.0) and np.allclose(rho[1, 0], row1), desired
        assert kd.rescaled and kd.measurements == 1 and len(kd.frames) == 2  # this frame kept too (30 mm away)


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
                                        ({"enabled": "maybe"}, "enabled"), ({"baseline": 20}, "Key 'baseline' not in"),
                                        ({"method": "flow"}, "Key 'method' not in"),  # measured, removed
                                        ({"blocks": [3]}, "blocks="),
                                        ({"max_pixels": 10}, "max_pixels=10"), ({"max_pixels": 4000.5}, "max_pixels"),
                                        ({"clip": float("inf")}, "clip=inf"), ({"desired": "perhaps"}, "desired")])
def test_bad_settings_are_one_line_errors_naming_the_setting(bad, match):
    from vs_lightning.servo.cnn import cnn_settings

    with pytest.raises(VSLightningError, match=match) as err:
        cnn_settings({"keyframe_depth": bad})
    assert "controller.keyframe_depth" in str(err.value) and "\n" not in str(err.value)


def test_the_cnn_controller_with_keyframe_depth_servos_a_training_family_episode():
    # a real servo episode: the shipped network in a training-family scene, the runner telling the
    # controller its motion; keyframes are kept and measured against, and the loop converges
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.onpolicy import rollouts

    ctrl = CNNController(ckpt="shipped")  # on by default
    kd = ctrl.feature.keyframes
    assert kd is not None and kd.enabled
    (run,) = rollouts(ctrl, n_scenes=1, episodes_per_scene=1, max_iterations=30)
    t = run.result.traces["t_err_mm"]
    assert kd.kept >= 2 and kd.measurements >= 1 and kd.scale is not None and kd.scale != 1.0  # exact: 1.0 is the untouched start value
    assert t[-1] < 0.2 * t[0]
    assert CNNController(ckpt="shipped", keyframe_depth={"enabled": False}).feature.keyframes is None


def test_the_diagnostics_keyframe_mode_through_its_cli(tmp_path):
    out = tmp_path / "diag"
    run = [sys.executable, str(ROOT / "diagnose.py"), "ckpt=shipped", "backend=onnx", "photometric.iterations=5",
           "scenes=[office]", "views_per_scene=1", "progress=false"]
    p = subprocess.run([*run, "keyframe_mm=30", "keyframe_depth.clip=3", f"out_dir={out}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    data = json.loads((out / "contraction.json").read_text())
    assert data["meta"]["keyframe_mm"] == 30.0 and data["translation"]["5mm"]["n"] == 1  # exact: the setting recorded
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


def test_the_pipelines_diagnostic_uses_the_controllers_baseline():
    """The pipeline's diagnostic of the loop's estimator (params.yaml diagnose.keyframe_mm) uses the
    controller's keyframe baseline."""
    import yaml

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert params["diagnose"]["keyframe_mm"] == KeyframeDepth().baseline_mm


def test_the_cnn_config_instantiates_with_its_keyframes():
    # Hydra hands the settings over as DictConfig / ListConfig (blocks), as evaluate.py does
    from hydra import compose, initialize_config_dir

    from vs_lightning.servo.benchmark.evaluate import make_controller

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name="evaluate", overrides=["controller=cnn", "controller.ckpt=shipped",
                                                         "controller.keyframe_depth.blocks=[2,3]"])
    ctrl = make_controller(cfg.controller)
    assert ctrl.feature.keyframes.blocks == [2, 3] and ctrl.settings.keyframe_depth.baseline_mm == 30.0  # exact: the setting stored
