"""`python -m vs_lightning.benchmark_weights`: the pipeline's benchmark and diagnostic for other weights.

The commands come from the real dvc.yaml and params.yaml; each composes (Hydra) with the program
it runs. The end-to-end run at tiny sizes is in tests/test_pipeline.py (slow-marked, CI runs it)."""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from vs_lightning.benchmark_weights import benchmark_weights, pipeline_commands, weights_commands
from vs_lightning.errors import VSLightningError

ROOT = Path(__file__).resolve().parents[1]


def _words(cmd: str) -> dict[str, str]:
    return {w.split("=", 1)[0]: w.split("=", 1)[1] for w in shlex.split(cmd) if "=" in w}


def test_the_pipelines_runs_for_other_weights_differ_only_in_weights_controllers_and_folder(tmp_path):
    out = tmp_path / "mine"
    stages = weights_commands("shipped", out, root=ROOT)
    assert len(stages["evaluate"]) == len(pipeline_commands("evaluate", ROOT)) == 6
    assert len(stages["diagnose"]) == len(pipeline_commands("diagnose", ROOT)) == 4
    for stage, changed in (("evaluate", {"out_dir", "controller.names", "controller.cnn.ckpt"}),
                           ("diagnose", {"out_dir", "ckpt"})):
        for ours, theirs in zip(stages[stage], pipeline_commands(stage, ROOT)):
            mine, pipe = _words(ours), _words(theirs)
            assert mine["out_dir"] == str(out.joinpath(*Path(pipe["out_dir"]).parts[1:]))
            # every other setting is the pipeline's: the same episodes, views, seeds, camera
            assert {k: v for k, v in mine.items() if k not in changed} == \
                   {k: v for k, v in pipe.items() if k not in changed}
            assert "outputs/" not in ours.replace(str(out), "")
            if stage == "evaluate":
                assert mine["controller.names"] == "[cnn]" and mine["controller.cnn.ckpt"] == "shipped"
            else:
                assert mine["ckpt"] == "shipped" and pipe["ckpt"] == "outputs/train/checkpoints/best.ckpt"
    every = weights_commands("shipped", out, controllers=None, root=ROOT)["evaluate"]
    assert all(_words(c)["controller.names"] == "null" for c in every)  # 'controllers=null': the peers too
    # params.yaml's values are in: the medium run has the pipeline's episodes per scene
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert _words(stages["evaluate"][0])["episodes"] == str(params["evaluate"]["episodes"])


def test_each_evaluate_run_composes_with_the_weights_set_on_the_cnn(tmp_path):
    from hydra import compose, initialize_config_dir

    ckpt = ROOT / "src/vs_lightning/weights/cpu_long.pt"
    commands = weights_commands(str(ckpt), tmp_path, root=ROOT)["evaluate"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for cmd in commands:
            words = shlex.split(cmd)
            assert words[:2] == ["python", "evaluate.py"]
            cfg = compose("evaluate", overrides=words[2:])
            assert cfg.controller.cnn.ckpt == str(ckpt) and list(cfg.controller.names) == ["cnn"]
            assert cfg.out_dir.startswith(str(tmp_path))


def test_bad_settings_are_one_line_errors_and_nothing_is_written(tmp_path, monkeypatch):
    out = tmp_path / "out"
    with pytest.raises(VSLightningError, match="no such checkpoint file"):
        benchmark_weights(str(tmp_path / "missing.ckpt"), out)
    with pytest.raises(VSLightningError, match="jobs=0"):
        benchmark_weights("shipped", out, jobs=0)
    monkeypatch.chdir(tmp_path)  # no dvc.yaml here
    with pytest.raises(VSLightningError, match="dvc.yaml not found.*project's root"):
        benchmark_weights("shipped", out)
    (tmp_path / "dvc.yaml").write_text((ROOT / "dvc.yaml").read_text())
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"evaluate": {"jobs": 2}}))
    with pytest.raises(VSLightningError, match="has no 'evaluate.controllers'"):
        benchmark_weights("shipped", out)
    assert not out.exists()


def test_cli_names_the_missing_checkpoint_setting(tmp_path):
    p = subprocess.run([sys.executable, "-m", "vs_lightning.benchmark_weights", f"out_dir={tmp_path / 'o'}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "ckpt" in lines[0], p.stderr
    assert not (tmp_path / "o").exists()
