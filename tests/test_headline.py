"""The pipeline's headline (``outputs/report/headline/``, ``dvc metrics show``): a few values per
controller, the training and each diagnostic run, picked from the real benchmark and diagnostic
JSON — here that of tiny ``evaluate.py`` and ``diagnose.py`` runs — and ≤ 60 values for the
benchmark's controllers, however many scenes and sizes the full JSON files hold."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from vs_lightning.errors import VSLightningError
from vs_lightning.headline import (CONTRACTION_RUNS, count_values, headline, read_headline,
                                   write_headline)

ROOT = Path(__file__).resolve().parents[1]
CAMERA = ["camera.width=64", "camera.height=48", "progress=false"]
EVALUATE = ["controller=all", "controller.names=[oracle,photometric]", "max_iterations=10", "outputs.video=false",
            "outputs.plot_episodes=0", *CAMERA]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Real inputs: the benchmark's medium and paper_house runs (oracle and photometric, one
    episode each), the diagnostic with the oracle and, under changed light, the no-motion estimator;
    a training run's metrics.json; then the report on them (``build_report``)."""
    from vs_lightning.report import build_report

    base = tmp_path_factory.mktemp("headline")
    commands = [
        ["evaluate.py", "scene=vssd/house", "tier=easy", "episodes=1", f"out_dir={base}/evaluate/medium", *EVALUATE],
        ["evaluate.py", "scene=vssd/house", "episode=paper_house", f"out_dir={base}/evaluate/paper_house", *EVALUATE],
        ["diagnose.py", "estimator=oracle", "scenes=[house]", "views_per_scene=1", f"out_dir={base}/diagnose", *CAMERA],
        ["diagnose.py", "estimator=zero", "scenes=[house]", "views_per_scene=1", "lighting=mixed",
         f"out_dir={base}/diagnose/lighting", *CAMERA],
    ]
    env = {k: v for k, v in os.environ.items() if k != "VS_LIGHTNING_ROOT"}

    def run(args):
        return subprocess.run([sys.executable, str(ROOT / args[0]), *args[1:]], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=600)

    with ThreadPoolExecutor(2) as pool:
        for p in pool.map(run, commands):
            assert p.returncode == 0, (p.args, p.stderr[-2000:])
    train = base / "train"
    train.mkdir()
    # the keys models/training.py's metrics.json has (a training run: tests/test_pipeline.py)
    (train / "metrics.json").write_text(json.dumps({
        "status": "time_limit", "message": None, "global_step": 7, "max_steps": 12, "epoch": 0, "wall_time_s": 3.5,
        "metrics": {"val/pose_err": 0.25}, "best_model_path": None, "best_model_score": 0.125}))
    build_report(base / "evaluate", train, base / "report", base / "diagnose")
    return base


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


def test_the_headline_is_picked_from_the_report_and_diagnostic_json(runs):
    report = _json(runs / "report" / "metrics.json")
    rows = {f.stem: _json(f) for f in sorted((runs / "report" / "headline").glob("*.json"))}
    assert set(rows) == {"oracle", "photometric", "training", "contraction", "contraction_lighting"}
    for name in ("oracle", "photometric"):
        m = report[name]
        assert rows[name] == {"success": m["success_rate"], "precise": m["precise_rate"],
                              "final_t_mm": m["median_translation_error_mm"],
                              "final_r_deg": m["median_rotation_error_deg"], "iterations": m["mean_iterations"],
                              "house_residual_pct": m["paper_house"]["residual_pct"]}
    # two controllers, two different rows: read from their results, not a constant
    assert rows["oracle"]["final_t_mm"] != rows["photometric"]["final_t_mm"]
    assert rows["training"] == {"status": "time_limit", "steps": 7, "max_steps": 12, "best_val_pose_err": 0.125}
    own = _json(runs / "diagnose" / "contraction.json")
    relit = _json(runs / "diagnose" / "lighting" / "contraction.json")
    for row, result in ((rows["contraction"], own), (rows["contraction_lighting"], relit)):
        s = result["summary"]
        assert row == {"t_ratio_p90_max": s["max_translation_ratio_p90"],
                       "r_ratio_p90_max": s["max_rotation_ratio_p90"], "contracts_p90": s["contracts_p90"]}
    # the oracle contracts, the no-motion estimator does not (ratio 1 at every size)
    assert rows["contraction"]["contracts_p90"] is True and rows["contraction_lighting"]["contracts_p90"] is False
    assert rows["contraction_lighting"]["t_ratio_p90_max"] == pytest.approx(1.0)
    # the files hold far more: every scene, size and lighting of the same runs
    full = count_values(report) + count_values(own) + count_values(relit)
    assert count_values(rows) == 2 * 6 + 4 + 2 * 3 < full / 10
    assert read_headline(runs / "report" / "metrics.json", runs / "train", runs / "diagnose") == rows


def _default_controllers() -> list[str]:
    """The benchmark's controllers: conf/controller/all.yaml's (what ``controller.names=null`` runs)."""
    defaults = yaml.safe_load((ROOT / "conf" / "controller" / "all.yaml").read_text())["defaults"]
    return [d.split("@")[1] for d in defaults if isinstance(d, str) and "@" in d]


def test_the_headline_of_the_whole_benchmark_has_at_most_60_values(runs):
    """Every controller of the benchmark (each with the real oracle entry of the report) and all
    four diagnostic runs (each the real diagnostic's result)."""
    controllers = _default_controllers()
    assert "cnn" in controllers and len(controllers) >= 5
    oracle = _json(runs / "report" / "metrics.json")["oracle"]
    own = _json(runs / "diagnose" / "contraction.json")
    rows = headline({c: oracle for c in controllers}, _json(runs / "train" / "metrics.json"),
                    {name: own for name in CONTRACTION_RUNS})
    assert count_values(rows) == 6 * len(controllers) + 4 + 3 * len(CONTRACTION_RUNS) <= 60


def test_dvc_metrics_show_prints_the_headline(runs, tmp_path):
    """What ``dvc metrics show`` reads from the folder, as dvc.yaml's report stage registers it:
    every headline value, nothing else."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    metrics = stages["report"]["metrics"]
    assert metrics == ["outputs/report/headline"]  # the pipeline's only metrics
    assert not [name for name, stage in stages.items() if stage.get("metrics") and name != "report"]
    (tmp_path / "outputs" / "report" / "headline").mkdir(parents=True)
    for f in (runs / "report" / "headline").glob("*.json"):
        (tmp_path / "outputs" / "report" / "headline" / f.name).write_text(f.read_text())
    (tmp_path / "dvc.yaml").write_text(yaml.safe_dump({"stages": {"report": {"cmd": "true", "metrics": metrics}}}))
    dvc = str(Path(sys.executable).parent / "dvc")
    assert subprocess.run([dvc, "init", "--no-scm", "-q"], cwd=tmp_path).returncode == 0
    p = subprocess.run([dvc, "metrics", "show", "--json"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    shown = {Path(k).stem: v["data"] for k, v in json.loads(p.stdout)[""]["data"].items()}
    assert shown == {f.stem: _json(f) for f in (runs / "report" / "headline").glob("*.json")}
    p = subprocess.run([dvc, "metrics", "show"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    lines = p.stdout.splitlines()
    assert len(lines) == 1 + len(shown), p.stdout  # a table of one row per file, the columns they share
    assert lines[0].split()[0] == "Path" and "success" in lines[0].split() and "contracts_p90" in lines[0].split()


def test_a_rerun_leaves_no_row_of_a_controller_no_longer_benchmarked(tmp_path):
    write_headline(headline({"pnp": {"episodes": 1, "success_rate": 1.0}}), tmp_path / "h")
    write_headline(headline({"cnn": {"episodes": 1, "success_rate": 0.5}}), tmp_path / "h")
    assert sorted(f.name for f in (tmp_path / "h").iterdir()) == ["cnn.json"]
    assert _json(tmp_path / "h" / "cnn.json") == {"success": 0.5}


def test_rows_without_results_are_left_out_and_names_cannot_collide():
    rows = headline({"cnn": {"episodes": 0}}, None, {"contraction": None, "contraction_refined": {"summary": {}}})
    assert rows == {}
    with pytest.raises(VSLightningError, match="controller named 'training'"):
        headline({"training": {"episodes": 1, "success_rate": 1.0}})
    with pytest.raises(VSLightningError, match="unknown diagnostic run"):
        headline({}, None, {"contraction_elsewhere": {"summary": {}}})
