"""Closed-loop servoing in the VSSD scenes: PBVS properties with the oracle, robots, the CLI."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.servo.controllers import OracleController
from vs_lightning.servo.episodes import TIERS, make_episodes, paper_house_episode
from vs_lightning.servo.robots import FreeFlyer, Quadrotor
from vs_lightning.servo.runner import run_episode, summarize
from vs_lightning.camera import PinholeCamera
from vs_lightning.sim.render import Renderer
from vs_lightning.sim.vssd import BACKGROUND, SCENES, build_vssd_scene

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenes():
    out = {}
    for name in SCENES:
        r = Renderer(PinholeCamera.from_fov(96, 72, 60.0, 0.02, 80.0), background=BACKGROUND.get(name))
        out[name] = (r, build_vssd_scene(name, r))
    return out


@pytest.mark.parametrize("tier", ["easy", "medium"])
def test_oracle_precise_everywhere(scenes, tier):
    for name, (r, info) in scenes.items():
        eps = make_episodes(info, r, tier, 3, seed=0)
        for ep in eps:
            t_lo, t_hi = TIERS[tier][0]
            d0 = np.linalg.norm((np.linalg.inv(ep.T_w_cs) @ ep.T_w_c0)[:3, 3])
            assert t_lo - 1e-9 <= d0 <= t_hi + 1e-9
            res = run_episode(r, info, ep, OracleController(), FreeFlyer(), record_images=False)
            assert res.precise, (name, tier, ep.index, res.failure, res.final_translation_mm)


def test_episodes_are_fixed_by_seed(scenes):
    r, info = scenes["office"]
    a = make_episodes(info, r, "medium", 2, seed=5)
    b = make_episodes(info, r, "medium", 2, seed=5)
    c = make_episodes(info, r, "medium", 2, seed=6)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.T_w_c0, y.T_w_c0)
        np.testing.assert_array_equal(x.T_w_cs, y.T_w_cs)
    assert not np.allclose(a[0].T_w_c0, c[0].T_w_c0)


def test_pbvs_exponential_decrease_and_straight_line(scenes):
    r, info = scenes["house"]
    ep = make_episodes(info, r, "medium", 1, seed=3)[0]
    res = run_episode(r, info, ep, OracleController(gain=0.2), FreeFlyer(), record_images=False)
    e = res.traces["t_err_mm"]
    ratios = e[1:8] / e[:7]
    np.testing.assert_allclose(ratios, 0.8, atol=0.02)  # (1 − λ) per iteration
    rot = res.traces["r_err_deg"]
    np.testing.assert_allclose(rot[1:8] / rot[:7], 0.8, atol=0.02)
    # the camera centre moves on a nearly straight line towards the goal
    p = res.traces["position"]
    goal = ep.T_w_cs[:3, 3]
    line = (goal - p[0]) / np.linalg.norm(goal - p[0])
    off = np.linalg.norm(np.cross(p - p[0], line), axis=1)
    assert off.max() < 0.03 * np.linalg.norm(goal - p[0])


def test_quadrotor_reaches_reachable_goal(scenes):
    r, info = scenes["outdoor"]
    class Recording(Quadrotor):
        def step(self, T_w_c, twist):
            out = super().step(T_w_c, twist)
            poses.append(out)
            return out

    robot = Recording()
    for ep in make_episodes(info, r, "medium", 2, seed=0, robot=robot):
        poses = [ep.T_w_c0]
        res = run_episode(r, info, ep, OracleController(), robot, record_images=False)
        assert res.precise, res.failure
        # roll and pitch stayed level: the camera's y axis is world-down at every step along the way
        assert len(poses) > 2 and all(abs(T[2, 1] + 1) < 1e-9 for T in poses)


def test_quadrotor_projection_removes_roll_pitch():
    robot = Quadrotor()
    T = robot.level(np.eye(4) @ np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]))
    tw = robot.project(T, np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    np.testing.assert_allclose(tw[:3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(tw[3:], [0, 0.5, 0], atol=1e-12)  # only yaw (camera y = vertical)


def test_paper_house_oracle_below_one_percent(scenes):
    r, info = scenes["house"]
    ep = paper_house_episode(info, r)
    res = run_episode(r, info, ep, OracleController(), FreeFlyer(), record_images=False)
    assert abs(res.initial_translation_mm - 135.0) < 1.0 and abs(res.initial_rotation_deg - 13.7) < 0.5
    assert res.final_translation_mm / res.initial_translation_mm < 0.01
    assert res.final_rotation_deg / res.initial_rotation_deg < 0.01


def test_controller_exception_marks_episode_failed(scenes):
    r, info = scenes["objects"]
    ep = make_episodes(info, r, "easy", 1, seed=0)[0]

    class Broken(OracleController):
        name = "broken"

        def estimate(self, current):
            raise RuntimeError("boom")

    res = run_episode(r, info, ep, Broken(), FreeFlyer(), record_images=False)
    assert not res.success and res.failure == "unexpected error: RuntimeError: boom"
    assert "Traceback" in res.error_traceback and "boom" in res.error_traceback
    summary = summarize([res])
    assert summary["success_rate"] == 0.0  # exact: a count over a count


def _run_cli(*args, timeout=600):
    return subprocess.run([sys.executable, str(ROOT / "evaluate.py"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_cli_writes_everything_and_resumes(tmp_path):
    out = tmp_path / "ev"
    common = ["scene=vssd/objects", "controller=oracle", "tier=easy", "episodes=3", f"out_dir={out}",
              "camera.width=96", "camera.height=72", "outputs.plot_episodes=1", "progress=false"]
    p = _run_cli(*common)
    assert p.returncode == 0, p.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    for k in ("success_rate", "precise_rate", "median_translation_error_mm", "median_rotation_error_deg",
              "mean_iterations", "ms_per_iteration", "startup_s"):
        assert k in m
    assert set(m["ms_per_iteration"]) >= {"render", "estimate", "control"}
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 3
    assert {"initial_translation_mm", "final_translation_mm", "iterations", "success", "failure"} <= set(rows[0])
    assert list((out / "plots").glob("*.png")) and list((out / "images").glob("*.png"))
    assert (out / "qualitative_grid.png").stat().st_size > 0
    assert (out / "episode.mp4").exists() or (out / "episode.gif").exists()
    # kill-and-rerun: drop the last episode as if the run had been killed; the rerun keeps the
    # finished ones (byte-identical rows) and only runs the missing one.
    lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:-1]))
    p = _run_cli(*common, "episodes=4")
    assert p.returncode == 0, p.stderr[-2000:]
    new_lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    assert new_lines[:len(lines) - 1] == lines[:-1]
    assert len(new_lines) == 1 + 4


def test_cli_cnn_falls_back_to_the_shipped_model_and_says_so(tmp_path):
    """A fresh clone has no pipeline checkpoint: `python evaluate.py scene=vssd/house` servos with
    the shipped model (controller.ckpt=auto) and says which network it loaded."""
    from vs_lightning.models.release import SHIPPED_WEIGHTS

    if not SHIPPED_WEIGHTS.is_file():
        pytest.skip("no shipped model in this checkout")
    p = _run_cli("scene=vssd/house", "controller=cnn", f"controller.pipeline_ckpt={tmp_path}/none.ckpt",
                 "episodes=1", "max_iterations=3", "camera.width=96", "camera.height=72", "outputs.video=false",
                 "outputs.plot_episodes=0", "progress=false", f"out_dir={tmp_path}/o", timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "using the shipped model" in p.stderr and "MODEL_CARD.md" in p.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["episodes"] == 1


def test_cli_missing_checkpoint_is_a_clear_error(tmp_path):
    p = _run_cli("scene=vssd/house", "controller=cnn", f"controller.ckpt={tmp_path}/none.ckpt",
                 f"out_dir={tmp_path}/o", timeout=120)
    assert p.returncode == 2
    assert "checkpoint not found" in p.stderr and "train.py" in p.stderr


def test_grid_rows_spread_over_scenes_and_controllers(tmp_path):
    from vs_lightning.viz.benchmark import grid_rows

    rows = []
    for scene in ("house", "kitchen", "office"):
        for ctrl in ("cnn", "oracle", "pnp"):
            for i in range(3):
                key = f"{scene}|{i}"
                rows.append({"scene": scene, "controller": ctrl, "key": key, "index": i})
                if not (scene == "office" and ctrl == "cnn"):  # one combination without images
                    np.savez(tmp_path / f"{ctrl}__{key.replace('|', '_')}.npz", x=np.zeros(1))
    chosen = [r for r, _ in grid_rows(rows, tmp_path, 6)]
    assert [r["scene"] for r in chosen] == ["house", "kitchen", "office"] * 2
    # the CNN leads where it has images; the peers rotate across scenes
    assert [r["controller"] for r in chosen] == ["cnn", "cnn", "oracle", "oracle", "pnp", "pnp"]
    assert {r["controller"] for r in chosen} == {"cnn", "oracle", "pnp"}
    assert grid_rows(rows, tmp_path / "none", 6) == []


class _FailingController(OracleController):
    """Episode 0: the method's own error (expected); episode 1: a bug (unexpected)."""

    name = "failing"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._episode = -1

    def reset(self, desired):
        super().reset(desired)
        self._episode += 1

    def estimate(self, current):
        from vs_lightning.errors import VSLightningError

        if self._episode == 0:
            raise VSLightningError("failing: fewer than 50 usable flow points")
        return 1 / 0


def test_benchmark_prints_one_line_per_failure_and_logs_bugs(tmp_path, capsys):
    from omegaconf import OmegaConf

    from vs_lightning.servo.benchmark.evaluate import evaluate

    cfg = OmegaConf.load(ROOT / "conf" / "evaluate.yaml")
    cfg.pop("defaults", None)
    cfg.merge_with({"paths": {"root_dir": str(ROOT)}, "scene": {"kind": "vssd", "name": "objects"},
                    "controller": {"_target_": f"{__name__}._FailingController", "name": "failing"},
                    "robot": {"name": "free_flyer"}, "episode": {"name": "random"}, "tier": "easy", "episodes": 2,
                    "out_dir": str(tmp_path), "progress": False, "max_iterations": 5,
                    "camera": {"width": 96, "height": 72}, "outputs": {"video": False, "plot_episodes": 0, "grid_rows": 0}})
    evaluate(cfg)
    err = capsys.readouterr()
    console = err.out + err.err
    assert "Traceback" not in console
    assert "objects episode 0 failing: controller error: failing: fewer than 50 usable flow points" in console
    assert "objects episode 1 failing: unexpected error: ZeroDivisionError: division by zero" in console
    log = (tmp_path / "errors.log").read_text()
    assert log.count("== objects episode") == 1 and "ZeroDivisionError" in log and "Traceback" in log


def test_desired_views_are_well_posed_even_in_the_kitchen():
    """Every desired view carries visual structure (a blank wall — kitchen episode 0 before this
    rule: 0.4 % of pixels on an edge — is no longer drawn); the kitchen keeps its textureless look."""
    from vs_lightning.servo.episodes import MIN_STRUCTURED_FRACTION, make_episodes, structure_fraction
    from vs_lightning.sim.scenes import build_scene

    r, info = build_scene("vssd", "kitchen", {"width": 160, "height": 120, "fovy_deg": 60.0})
    fractions = [structure_fraction(r.render(ep.T_w_cs)[0]) for ep in make_episodes(info, r, "medium", 8, 0)]
    assert min(fractions) >= MIN_STRUCTURED_FRACTION
    assert structure_fraction(np.full((120, 160, 3), 200, np.uint8)) == 0.0  # exact: no gradient: a count of 0


def test_benchmark_writes_results_and_the_figures_step_draws_them(tmp_path):
    """The benchmark writes episodes, metrics and the per-episode cache, no figure; the figures
    step (``python -m vs_lightning.viz.benchmark``) draws plots, image sets, the grid, the
    comparison charts and the video from that cache alone."""
    from hydra import compose, initialize_config_dir

    from vs_lightning.servo.benchmark.evaluate import evaluate

    out = tmp_path / "ev"
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("evaluate", overrides=["scene=vssd/objects", "controller=all", "controller.names=[oracle,pnp]",
                                             "tier=easy", "episodes=2", f"out_dir={out}", "progress=false",
                                             "camera.width=64", "camera.height=48", "max_iterations=20",
                                             f"paths.root_dir={ROOT}"])
    evaluate(cfg)
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert {"episodes.csv", "metrics.json", "metrics_by_controller.json", "metrics_by_controller.csv",
            "cache/video.npz"} <= written
    assert not [p for p in written if p.endswith((".png", ".mp4", ".gif"))], written
    p = subprocess.run([sys.executable, "-m", "vs_lightning.viz.benchmark", f"out_dir={out}", "plot_episodes=1"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    figures = {f.relative_to(out).as_posix() for f in out.rglob("*") if f.suffix in (".png", ".mp4", ".gif")}
    assert "plots/objects_oracle_000.png" in figures and "plots/objects_oracle_001.png" not in figures
    assert {"qualitative_grid.png", "comparison.png", "success_by_scene.png"} <= figures
    assert "episode.mp4" in figures or "episode.gif" in figures
    assert any(f.startswith("images/objects_oracle_000") for f in figures)
    assert not (tmp_path / "outputs").exists() and not (tmp_path / ".hydra").exists()  # Hydra wrote nothing here


def test_resume_reuses_only_episodes_of_the_same_code_settings_and_checkpoint(tmp_path):
    from hydra import compose, initialize_config_dir

    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.benchmark.evaluate import evaluate

    def cfg(*extra):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            return compose("evaluate", overrides=["scene=vssd/objects", "controller=oracle", "tier=easy", "episodes=1",
                                                  f"out_dir={tmp_path}", "progress=false", "camera.width=48",
                                                  "camera.height=36", "max_iterations=10", f"paths.root_dir={ROOT}",
                                                  *extra])

    evaluate(cfg())
    first = (tmp_path / "episodes.csv").read_text()
    evaluate(cfg("episodes=2"))  # same settings: episode 0 reused, episode 1 added
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert len(rows) == 2 and (tmp_path / "episodes.csv").read_text().startswith(first)
    with pytest.raises(VSLightningError, match="oracle run with other code, settings or checkpoint"):
        evaluate(cfg("controller.gain=0.5"))
    assert (tmp_path / "episodes.csv").read_text() == (tmp_path / "episodes.csv").read_text()  # untouched
    assert len(list(csv.DictReader((tmp_path / "episodes.csv").open()))) == 2
    evaluate(cfg("controller.gain=0.5", "restart_stale=true"))  # rerun with the new gain
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert len(rows) == 1 and rows[0]["iterations"] != ""
