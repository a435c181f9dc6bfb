"""Pipeline smoke tests: every DVC stage at tiny sizes, then `dvc repro` again has nothing to do;
and `python -m vs_lightning.benchmark_weights` (the pipeline's benchmark for the shipped weights).

About 110 s and 105 s of their own (fifteen and ten stage processes), together most of the default
suite's budget: marked ``slow`` and run by ``make test-pipeline``, which CI (``.ci/run``) runs
after ``make test``."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from vs_lightning.headline import count_values

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "render": {"num_scenes": 2, "frames_per_sequence": 12, "test_frames_per_sequence": 6, "width": 64, "height": 48,
               "seed": 0, "trajectory": "mixed", "relight_fraction": 0.3, "blank_room_fraction": 0.5},
    "train": {"experiment": "cpu", "max_steps": 4, "max_minutes": "null", "seed": 1,
              "extra": "data.batch_size=4 data.num_workers=0 data.val_pairs=8 'data.image_size=[48,64]' "
                       "trainer.val_check_interval=2 trainer.num_sanity_val_steps=0 "
                       "threads=1 callbacks.last_checkpoint.every_n_train_steps=2"},
    "diagnose": {"views_per_scene": 1, "lighting_views_per_scene": 1, "seed": 1},
    "evaluate": {"tier": "easy", "episodes": 1, "jobs": 2, "seed": 0, "scenes": "[objects]", "controllers": "[cnn,oracle,photometric]",
                 "lighting_episodes": 2, "tier_episodes": 1, "quadrotor_episodes": 1, "quadrotor_scenes": "[objects]",
                 "camera_width": 96, "camera_height": 72,
                 "extra": "max_iterations=12 outputs.video=false outputs.plot_episodes=1"},
}


def _tiny_params() -> dict:
    """The project's params with the tiny sizes over them: a knob added to params.yaml is here too."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for section, values in TINY.items():
        params[section] = {**params.get(section, {}), **values}
    return params


def _dvc(cwd: Path, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    env.pop("VS_LIGHTNING_ROOT", None)
    return subprocess.run([str(Path(sys.executable).parent / "dvc"), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.slow
def test_pipeline_all_stages_tiny(tmp_path):
    work = tmp_path / "repo"
    work.mkdir()
    for name in ("dvc.yaml", "train.py", "evaluate.py", "diagnose.py"):
        shutil.copy(ROOT / name, work / name)
    for name in ("conf", "src"):
        shutil.copytree(ROOT / name, work / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    (work / "params.yaml").write_text(yaml.safe_dump(_tiny_params()))
    assert _dvc(work, "init", "--no-scm", "-q").returncode == 0
    p = _dvc(work, "repro")
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    report = json.loads((work / "outputs/report/metrics.json").read_text())
    assert {"cnn", "oracle", "photometric"} <= set(report)  # the learned and a classical controller
    for m in report.values():
        assert "success_rate" in m and "per_scene" in m and "paper_house" in m
    assert (work / "outputs/report/report.md").read_text().startswith("# vs_lightning benchmark report")
    assert (work / "outputs/train/checkpoints/best.ckpt").is_file()
    contraction = json.loads((work / "outputs/diagnose/contraction.json").read_text())
    assert contraction["estimator"] == "cnn" and contraction["meta"]["scenes"] == ["objects"]
    report_md = (work / "outputs/report/report.md").read_text()
    assert "| pure translation | 5 mm |" in report_md
    for table in ("## Lighting change", "| controller | same | bright | dim |", "## Tiers", "## Robots"):
        assert table in report_md, (table, report_md[-3000:])
    assert (work / "outputs/report/figures/contraction.png").is_file()
    assert "### The same under changed light" in report_md and "current views lit mixed" in report_md
    assert "### The servo loop's estimator" in report_md and "photometric.iterations=5" in report_md
    assert "Training (experiment=cpu): **finished**, 4 of 4 planned steps" in report_md
    # nothing changed: every stage is up to date
    p = _dvc(work, "repro")
    assert p.returncode == 0
    assert "Running stage" not in p.stdout, p.stdout
    # the pipeline's metrics are the headline alone: a row per controller, the training, each
    # diagnostic run (the full JSON files are plain outputs)
    p = _dvc(work, "metrics", "show", "--json")
    assert p.returncode == 0, p.stderr
    shown = {Path(k).as_posix(): v["data"] for k, v in json.loads(p.stdout)[""]["data"].items()}
    rows = ("cnn", "oracle", "photometric", "training", "contraction", "contraction_lighting", "contraction_refined",
            "contraction_keyframe")
    assert set(shown) == {f"outputs/report/headline/{r}.json" for r in rows}, sorted(shown)
    assert count_values(shown) <= 60
    assert shown["outputs/report/headline/cnn.json"]["success"] == report["cnn"]["success_rate"]
    assert shown["outputs/report/headline/training.json"] == {
        "status": "finished", "steps": 4, "max_steps": 4,
        "best_val_pose_err": json.loads((work / "outputs/train/metrics.json").read_text())["best_model_score"]}
    p = _dvc(work, "metrics", "show")
    assert p.returncode == 0 and len(p.stdout.splitlines()) == 1 + len(rows), p.stdout
    print(p.stdout)  # what a user sees (pytest -s)
    p = _dvc(work, "plots", "show", "--out", str(tmp_path / "plots"))
    assert p.returncode == 0, p.stderr
    # a training parameter changed: train and what follows rerun, prepare does not
    params = yaml.safe_load((work / "params.yaml").read_text())
    params["train"]["seed"] = 2
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    p = _dvc(work, "status")
    assert "train" in p.stdout and "prepare" not in p.stdout, p.stdout


@pytest.mark.slow
def test_benchmark_weights_runs_the_pipelines_benchmark_for_the_shipped_model(tmp_path):
    """`make benchmark-shipped`'s module at tiny sizes: the pipeline's evaluate and diagnose runs
    with the shipped weights, then the report saying which weights it measured."""
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(_tiny_params()))
    out = tmp_path / "shipped"
    p = subprocess.run([sys.executable, "-m", "vs_lightning.benchmark_weights", "ckpt=shipped", f"out_dir={out}",
                        f"params={tmp_path / 'params.yaml'}"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    report_md = (out / "report/report.md").read_text()
    assert "CNN weights: the shipped model" in report_md and "Training (" not in report_md
    assert set(json.loads((out / "report/metrics.json").read_text())) == {"cnn"}
    for run in ("medium", "lighting", "quadrotor", "easy", "hard", "paper_house"):
        rows = (out / "evaluate" / run / "episodes.csv").read_text().splitlines()
        assert len(rows) >= 2 and all(",cnn," in r for r in rows[1:]), run
    for log in sorted((out / "logs" / "evaluate").glob("*.log")):  # the CNN says which weights it loaded
        assert "using the shipped model" in log.read_text(), log
    for sub in ("", "lighting", "refined", "keyframe"):
        assert (out / "diagnose" / sub / "contraction.json").is_file(), sub
    assert "### ... with the loop's keyframe" in report_md and "## Robots" in report_md
