"""Servo runs on the training scene family (servo/onpolicy.py) and the stop-rule replay on them."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from vs_lightning.servo.controllers import OracleController
from vs_lightning.servo.onpolicy import FIRST_INDEX, rollouts

ROOT = Path(__file__).resolve().parents[1]


def test_oracle_rollouts_in_training_scenes_record_what_was_measured():
    runs = list(rollouts(OracleController(), n_scenes=1, episodes_per_scene=2, max_iterations=25,
                         camera_width=64, camera_height=48))
    assert len(runs) == 2 and {r.scene_index for r in runs} == {FIRST_INDEX}
    for r in runs:
        res = r.result
        n = res.iterations
        assert len(r.measured_translation_mm) == n == len(res.traces["t_err_mm"])
        # the oracle measures the truth: its measured sizes are the runner's true errors
        np.testing.assert_allclose(r.measured_translation_mm, res.traces["t_err_mm"], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(r.measured_rotation_deg, res.traces["r_err_deg"], rtol=1e-6, atol=1e-6)
        assert res.traces["t_err_mm"][-1] < 0.2 * res.traces["t_err_mm"][0]  # the loop ran and converged


def test_stop_rule_replay_stops_where_the_rule_first_holds():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from stop_rule_study import replay, stop_iteration

    meas = np.array([9.0, 5.0, 0.5, 0.5, 3.0, 0.5, 0.5, 0.5, 0.2])
    rot = np.zeros_like(meas)
    assert stop_iteration(meas, rot, 1.0, 0.3, 2) == 3
    assert stop_iteration(meas, rot, 1.0, 0.3, 3) == 7  # the run at 4 breaks the first streak
    assert stop_iteration(meas, rot, 0.1, 0.3, 1) is None
    true = np.array([100.0, 60.0, 30.0, 20.0, 12.0, 8.0, 5.0, 3.0, 2.0])
    run = {"t_err_mm": true, "r_err_deg": np.full(9, 0.1), "meas_t_mm": meas, "meas_r_deg": rot,
           "desired_distance_m": 1.5, "failed": False}
    early = replay([run], {"t_mm": 1.0, "r_deg": 0.3, "patience": 2})
    assert early["median_t_mm"] == 20.0 and early["precise"] == 0.0 and early["mean_iterations"] == 4  # exact: medians and rates of given values
    assert early["success"] == 1.0  # exact: a count over a count
    never = replay([run], {"t_mm": None, "r_deg": None, "patience": 0})
    assert never["median_t_mm"] == 2.0 and never["precise"] == 1.0 and never["mean_iterations"] == 9  # exact: medians and rates of given values


def test_stop_rule_study_cli_refuses_a_missing_checkpoint_in_one_line(tmp_path):
    import subprocess

    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "stop_rule_study.py"), "--ckpt",
                        str(tmp_path / "nope.ckpt"), "--out", str(tmp_path / "out")], capture_output=True, text=True)
    errors = [line for line in p.stderr.splitlines() if line.startswith("error:")]
    assert p.returncode == 2 and len(errors) == 1 and "controller.ckpt" in errors[0] and "nope.ckpt" in errors[0]
    assert not (tmp_path / "out").exists()


def test_scene_indices_keep_weakly_textured_scenes_in_a_small_sample():
    """weak_scenes=K: K of the n indices are weakly textured training scenes (the generator's own
    flag), the others the first indices as before; 0 is the old selection."""
    from vs_lightning.servo.onpolicy import scene_indices
    from vs_lightning.sim.training_scenes import is_weakly_textured

    assert scene_indices(8, 0, 0) == [FIRST_INDEX + k for k in range(8)]
    idx = scene_indices(8, 0, 2)
    assert idx[:6] == [FIRST_INDEX + k for k in range(6)] and len(set(idx)) == 8
    assert all(is_weakly_textured(i, 0) for i in idx[6:]) and all(i >= FIRST_INDEX + 6 for i in idx[6:])
    import pytest

    with pytest.raises(ValueError, match="weak_scenes=9"):
        scene_indices(8, 0, 9)


def test_is_weakly_textured_is_the_generators_own_flag():
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer
    from vs_lightning.servo.onpolicy import scene_indices
    from vs_lightning.sim.training_scenes import build_training_scene, is_weakly_textured

    weak = scene_indices(1, 0, 1)[0]
    for index in (FIRST_INDEX, weak):
        info = build_training_scene(Renderer(PinholeCamera.from_fov(32, 24, 60.0, 0.02, 80.0)), index, 0, False)
        assert info.meta["weak_texture"] == is_weakly_textured(index, 0)
    assert is_weakly_textured(weak, 0) and not is_weakly_textured(FIRST_INDEX, 0)


def test_stop_rule_study_cli_refuses_more_weak_scenes_than_scenes(tmp_path):
    import subprocess

    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "stop_rule_study.py"), "--scenes", "2",
                        "--weak-scenes", "3", "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "--weak-scenes 3: expected 0 … --scenes (2)" in p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "out").exists()
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "stop_rule_study.py"), "--blank-scenes", "-1",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--blank-scenes -1: expected >= 0" in p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "out").exists()


def test_blank_rooms_are_textureless_training_family_scenes_the_rollouts_can_add():
    """blank_scenes=K adds K blank rooms (build_blank_room): far fewer textured pixels than the
    family's scenes, episodes still well-posed (make_episodes' own check), runs labelled."""
    import cv2

    from vs_lightning.camera import PinholeCamera
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.sim.render import Renderer
    from vs_lightning.servo.onpolicy import BLANK_PREFIX, build_blank_room
    from vs_lightning.sim.training_scenes import build_training_scene

    cam = PinholeCamera.from_fov(80, 60, 60.0, 0.02, 80.0)

    def textured_fraction(build) -> float:
        r = Renderer(cam)
        info = build(r)
        fr = []
        for ep in make_episodes(info, r, "medium", 2, 0):
            gray = cv2.cvtColor(r.render(ep.T_w_cs)[0], cv2.COLOR_RGB2GRAY).astype(np.float32)
            fr.append(float((np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1)) > 40).mean()))
        del r
        return float(np.mean(fr)), info

    blank, info = textured_fraction(lambda r: build_blank_room(r, FIRST_INDEX, 0))
    family, _ = textured_fraction(lambda r: build_training_scene(r, FIRST_INDEX, 0, False))
    assert info.name == f"{BLANK_PREFIX}{FIRST_INDEX:03d}" and info.meta["kind"] == "blank_room"
    assert blank < 0.5 * family, (blank, family)
    runs = list(rollouts(OracleController(), n_scenes=0, blank_scenes=1, episodes_per_scene=1, max_iterations=5,
                         camera_width=64, camera_height=48))
    assert [(r.scene_name, r.scene_kind) for r in runs] == [(info.name, "blank_room")]
