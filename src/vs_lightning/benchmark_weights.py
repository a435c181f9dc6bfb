"""The pipeline's benchmark for any weights: its benchmark and diagnostic runs, then its report.

    python -m vs_lightning.benchmark_weights ckpt=shipped            # = make benchmark-shipped
    python -m vs_lightning.benchmark_weights ckpt=outputs/runs/train/<time>/checkpoints/best.ckpt out_dir=outputs/mine
    python -m vs_lightning.benchmark_weights ckpt=shipped 'controllers=null'   # the classical peers again too

The runs are ``dvc.yaml``'s own ``evaluate`` and ``diagnose`` stage commands, filled in from
``params.yaml`` (the same tiers, episodes, seeds, views, lighting and camera as ``make demo``), with
three changes: the CNN's checkpoint is ``ckpt`` (``controller.cnn.ckpt=…`` and ``diagnose.py ckpt=…``),
only ``controllers`` run (the CNN by default: the classical peers do not depend on the weights,
the pipeline's report has their rows on the same episodes), and everything goes under ``out_dir``
(``evaluate/``, ``diagnose/``, ``logs/``, ``report/``). They run ``jobs`` at a time (its own
setting, default 2 like the pipeline's ``evaluate.jobs``, which is not read). ``report/report.md``
is the pipeline's report on these runs; with a checkpoint of a training run that wrote
``metrics.json`` it states that training's status and steps, as the pipeline's does. A killed run
resumes: each benchmark run keeps its finished episodes (``episodes.csv``) and a second call runs
only the missing ones; the diagnostic's four runs (≈ 2 min) run again. What it reads is checked
before anything runs: ``dvc.yaml`` and ``params.yaml`` in the working directory (the project's
root), the checkpoint's file.
"""
from __future__ import annotations

import os
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from vs_lightning.cli import MISSING, structured_app
from vs_lightning.errors import VSLightningError

__all__ = ["stage_commands", "pipeline_commands", "weights_commands", "benchmark_weights", "main"]

#: the pipeline stages whose commands are rerun, in order
STAGES = ("evaluate", "diagnose")


def stage_commands(root: str | os.PathLike = ".", params_file: str | os.PathLike | None = None,
                   only: tuple[str, ...] | None = None) -> dict[str, list[str]]:
    """``{stage: [command, …]}``: the stage commands of ``root/dvc.yaml`` (``only`` these stages,
    None: all) with ``${…}`` filled in from ``params_file`` (default ``root/params.yaml``), as DVC
    runs them."""
    import yaml

    root = Path(root)
    dvc_file = root / "dvc.yaml"
    params_path = Path(params_file) if params_file else root / "params.yaml"
    if not dvc_file.is_file():
        raise VSLightningError(f"benchmark_weights: {dvc_file} not found: run it from the project's root "
                               "(where dvc.yaml and params.yaml are)")
    if not params_path.is_file():
        raise VSLightningError(f"benchmark_weights: params file {params_path} not found")
    params = yaml.safe_load(params_path.read_text()) or {}
    stages = (yaml.safe_load(dvc_file.read_text()) or {}).get("stages", {})

    def filled(stage: str, cmd: str) -> str:
        def value(match: re.Match) -> str:
            node = params
            for part in match.group(1).split("."):
                if not isinstance(node, dict) or part not in node:
                    raise VSLightningError(f"benchmark_weights: {params_path} has no {match.group(1)!r} "
                                           f"(dvc.yaml's {stage} stage uses it)")
                node = node[part]
            return "null" if node is None else str(node)

        return re.sub(r"\$\{([\w.]+)\}", value, cmd)

    missing = sorted(set(only or ()) - set(stages))
    if missing:
        raise VSLightningError(f"benchmark_weights: {dvc_file} has no stage {', '.join(map(repr, missing))}")
    return {name: [filled(name, c) for c in (st["cmd"] if isinstance(st["cmd"], list) else [st["cmd"]])]
            for name, st in stages.items() if only is None or name in only}


def pipeline_commands(stage: str, root: str | os.PathLike = ".", params_file: str | os.PathLike | None = None
                      ) -> list[str]:
    """The shell commands that ``dvc.yaml``'s ``stage`` runs side by side (the quoted commands of
    its ``python -m vs_lightning.side_by_side`` line), filled in as :func:`stage_commands`."""
    words = shlex.split(" ".join(stage_commands(root, params_file, only=(stage,))[stage]))
    if words[:3] != ["python", "-m", "vs_lightning.side_by_side"]:
        raise VSLightningError(f"benchmark_weights: dvc.yaml's {stage} stage is not a side_by_side run")
    inner, skip = [], False
    for w in words[3:]:
        if skip:
            skip = False
        elif w in ("--jobs", "--logs"):
            skip = True
        elif not w.startswith("--"):
            inner.append(w)
    return inner


def _retarget(command: str, ckpt: str, out_dir: Path, controllers: str) -> str:
    """One pipeline command for the weights ``ckpt``, its outputs under ``out_dir``."""
    words = shlex.split(command)
    if words[:2] not in (["python", "evaluate.py"], ["python", "diagnose.py"]):
        raise VSLightningError(f"benchmark_weights: unexpected pipeline command {command!r}")
    evaluate = words[1] == "evaluate.py"
    out, seen = [], set()
    for w in words:
        key = w.split("=", 1)[0] if "=" in w else None
        if key == "out_dir":
            rel = Path(w.split("=", 1)[1])
            if rel.parts[:1] != ("outputs",):
                raise VSLightningError(f"benchmark_weights: unexpected out_dir in {command!r}")
            w = f"out_dir={out_dir.joinpath(*rel.parts[1:])}"
        elif key == "ckpt" and not evaluate:
            w = f"ckpt={ckpt}"
        elif key == "controller.names" and evaluate:
            w = f"controller.names={controllers}"
        if key:
            seen.add(key)
        out.append(w)
    needed = {"out_dir"} | ({"controller.names"} if evaluate else {"ckpt"})
    if needed - seen:
        raise VSLightningError(f"benchmark_weights: {command!r} sets no {', '.join(sorted(needed - seen))}")
    if evaluate:
        out.append(f"controller.cnn.ckpt={ckpt}")  # controller=all: each controller under its name
    return shlex.join(out)


def weights_commands(ckpt: str, out_dir: str | os.PathLike, controllers: str | None = "[cnn]",
                     root: str | os.PathLike = ".", params_file: str | os.PathLike | None = None
                     ) -> dict[str, list[str]]:
    """``{stage: commands}``: the pipeline's ``evaluate`` and ``diagnose`` commands for ``ckpt``
    (``shipped`` or a checkpoint path) into ``out_dir``; ``controllers`` None: every one."""
    controllers = "null" if controllers is None else str(controllers)
    return {stage: [_retarget(c, ckpt, Path(out_dir), controllers) for c in pipeline_commands(stage, root, params_file)]
            for stage in STAGES}


def _resolve_ckpt(ckpt: str) -> str:
    if ckpt == "shipped":
        return ckpt
    if ckpt in (MISSING, "", "auto"):
        raise VSLightningError("benchmark_weights: ckpt=shipped or ckpt=PATH (a .ckpt file) required")
    path = Path(ckpt).expanduser()
    if not path.is_file():
        raise VSLightningError(f"benchmark_weights: ckpt={ckpt}: no such checkpoint file")
    return str(path.resolve())


def _training_dir(ckpt: str) -> Path | None:
    """The training run a checkpoint came from (``RUN/checkpoints/X.ckpt`` with ``RUN/metrics.json``)."""
    if ckpt == "shipped":
        return None
    run = Path(ckpt).parent.parent
    return run if (run / "metrics.json").is_file() else None


def benchmark_weights(ckpt: str, out_dir: str | os.PathLike = "outputs/shipped", controllers: str | None = "[cnn]",
                      jobs: int = 2, params_file: str | os.PathLike | None = None) -> Path:
    """Run the pipeline's benchmark and diagnostic for ``ckpt`` and write its report; returns
    ``out_dir/report/report.md``."""
    from vs_lightning.report import build_report
    from vs_lightning.side_by_side import run_side_by_side

    if int(jobs) != jobs or jobs < 1:
        raise VSLightningError(f"benchmark_weights: jobs={jobs}: expected a whole number >= 1")
    ckpt = _resolve_ckpt(str(ckpt))
    out = Path(out_dir)
    stages = weights_commands(ckpt, out, controllers, ".", params_file)  # every file checked before a run
    # the commands call `python`: this interpreter's (a venv's), as `make demo` puts it on PATH
    os.environ["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    for stage, commands in stages.items():
        print(f"benchmark_weights: {stage}: {len(commands)} runs, {jobs} at a time (logs: {out / 'logs' / stage})",
              flush=True)
        rc = run_side_by_side(commands, jobs=int(jobs), logs=out / "logs" / stage)
        if rc:
            raise VSLightningError(f"benchmark_weights: the {stage} runs failed (exit {rc}); their logs: "
                                   f"{out / 'logs' / stage}; run it again to resume")
    train_dir = _training_dir(ckpt)
    what = ("the shipped model, `src/vs_lightning/weights/cpu_long.pt` (its `MODEL_CARD.md`)" if ckpt == "shipped"
            else f"`{ckpt}`")
    build_report(out / "evaluate", train_dir, out / "report", out / "diagnose",
                 note=f"CNN weights: {what}; the pipeline's episodes and views (`python -m vs_lightning.benchmark_weights`).")
    return out / "report" / "report.md"


@dataclass
class BenchmarkWeightsConfig:
    """``python -m vs_lightning.benchmark_weights ckpt=shipped|PATH key=value ...``"""

    ckpt: str = MISSING  # shipped (src/vs_lightning/weights) or a .ckpt file
    out_dir: str = "outputs/shipped"  # evaluate/, diagnose/, logs/, report/
    controllers: Optional[str] = "[cnn]"  # a list of conf/controller/all.yaml's names, or null: all of them
    jobs: int = 2  # runs side by side (as the pipeline's evaluate.jobs: 2)
    params: str = "params.yaml"  # the pipeline's sizes (a copy with other values runs those)


@structured_app("benchmark_weights", BenchmarkWeightsConfig)
def main(cfg: BenchmarkWeightsConfig) -> None:
    report = benchmark_weights(cfg.ckpt, cfg.out_dir, cfg.controllers, cfg.jobs, cfg.params)
    print(report.read_text())
    print(f"report: {report}")


if __name__ == "__main__":
    main()
