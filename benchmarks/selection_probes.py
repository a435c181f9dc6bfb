"""The model-selection probes (docs/model.md#choosing-a-network-the-contraction-diagnostic-and-the-probes), one command per checkpoint.

A candidate network is chosen on the contraction diagnostic and on servo runs in
*training-family* scenes — never on the benchmark's episodes. This runs the eight probes the
rounds compare, each a plain ``diagnose.py`` or ``benchmarks/stop_rule_study.py`` call (160×120
camera, seed 1), and writes one table row per checkpoint:

========  ================================================================  ==========
stage     command                                                           about
========  ================================================================  ==========
goal      ``diagnose.py views_per_scene=8 lighting=moved``                  35 s
diag      ``diagnose.py views_per_scene=6``                                 30 s
mixed     ``diagnose.py views_per_scene=8 lighting=mixed``                  40 s
loop      ``stop_rule_study.py --weak-scenes 2 --blank-scenes 2``           150 s
lmixed    … ``--lighting mixed``                                            165 s
moved     … ``--lighting moved``                                            170 s
hard      … ``--tier hard``                                                 155 s
blank     ``stop_rule_study.py --scenes 0 --blank-scenes 6``                90 s
========  ================================================================  ==========

(times: one 2-core CPU, alone). A stage whose result file exists is not run again, so a killed
run resumes where it stopped (``--force`` reruns); each stage's log is ``OUT/NAME/STAGE.log``.

    python benchmarks/selection_probes.py --ckpt outputs/r9shade/checkpoints/last.ckpt --name r9shade
    python benchmarks/selection_probes.py --ckpt shipped --name shipped --stages goal diag mixed
    python benchmarks/selection_probes.py --ckpt shipped --name shipped_int8 --backend onnx_int8   # int8 convolutions
    python benchmarks/selection_probes.py --ckpt shipped --name shipped_ph5 --photometric 5      # direct refinement
    python benchmarks/selection_probes.py --ckpt shipped --name shipped_tr2 --network-every 2 --stages loop lmixed blank moved hard  # tracked steps
    python benchmarks/selection_probes.py --summary shipped r9shade        # the table only

The table (``OUT/NAME/summary.md``, and printed): translation error ratio median range / p90 at
5–200 mm, spurious translation at a pure 1° rotation, the mixed medium-tier displacement's
ratio (median / p90), the estimate at the goal under moved lamps (median / p90 mm), and for each
loop probe the CNN's own stop rule replayed: success / precise, median final translation error.
"""
from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CAMERA = ("camera.width=160", "camera.height=120", "seed=1", "progress=false")
STUDY = ("--weak-scenes", "2", "--blank-scenes", "2")
#: stage -> (program, its arguments, the result file under the stage's folder)
STAGES: dict[str, tuple[str, tuple[str, ...], str]] = {
    "goal": ("diagnose.py", ("views_per_scene=8", "lighting=moved", *CAMERA), "contraction.json"),
    "diag": ("diagnose.py", ("views_per_scene=6", *CAMERA), "contraction.json"),
    "mixed": ("diagnose.py", ("views_per_scene=8", "lighting=mixed", *CAMERA), "contraction.json"),
    "loop": ("benchmarks/stop_rule_study.py", STUDY, "rules.csv"),
    "lmixed": ("benchmarks/stop_rule_study.py", (*STUDY, "--lighting", "mixed"), "rules.csv"),
    "moved": ("benchmarks/stop_rule_study.py", (*STUDY, "--lighting", "moved"), "rules.csv"),
    "hard": ("benchmarks/stop_rule_study.py", (*STUDY, "--tier", "hard"), "rules.csv"),
    "blank": ("benchmarks/stop_rule_study.py", ("--scenes", "0", "--blank-scenes", "6"), "rules.csv"),
}
LOOPS = ("loop", "lmixed", "blank", "moved", "hard")


def stage_command(stage: str, ckpt: str, folder: Path, backend: str | None = None,
                  photometric: int | None = None, network_every: int | None = None,
                  within_mm: float | None = None, settings: tuple[str, ...] = ()) -> list[str]:
    """The command line of ``stage`` on ``ckpt``, writing into ``folder``; ``backend``: the
    network's inference path (``onnx_int8``: int8 convolutions; default each program's own);
    ``photometric``: the direct refinement's iterations (default each program's own; the
    diagnostic then runs the servo graphs, ``backend=onnx`` unless another is given);
    ``network_every``: the loops' ``controller.tracking.network_every`` (the diagnostic's single
    pairs have no loop to track in); ``within_mm``: the loops' ``controller.tracking.within_mm``;
    ``settings``: the loops' other
    controller settings, ``GROUP.FIELD=VALUE`` (``stop_rule_study.py --set``)."""
    program, args, _ = STAGES[stage]
    if program == "diagnose.py":
        extra = [f"backend={backend}"] if backend else []
        if photometric is not None:
            extra = [f"backend={backend or 'onnx'}", f"photometric.iterations={photometric}"]
        return [sys.executable, str(ROOT / program), f"ckpt={ckpt}", *args, *extra, f"out_dir={folder}"]
    extra = ["--backend", backend] if backend else []
    if photometric is not None:
        extra += ["--photometric-iterations", str(photometric)]
    if network_every is not None:
        extra += ["--network-every", str(network_every)]
    if within_mm is not None:
        extra += ["--tracking-within-mm", f"{within_mm:g}"]
    for item in settings:
        extra += ["--set", item]
    return [sys.executable, str(ROOT / program), "--ckpt", ckpt, *args, *extra, "--out", str(folder)]


def run_probes(ckpt: str, name: str, out: Path, stages: list[str], force: bool = False,
               dry_run: bool = False, backend: str | None = None, photometric: int | None = None,
               network_every: int | None = None, within_mm: float | None = None,
               settings: tuple[str, ...] = ()) -> None:
    """Run ``stages`` on ``ckpt`` into ``out/name/STAGE/`` (skipping those already done)."""
    base = out / name
    for stage in stages:
        folder = base / stage
        result = folder / STAGES[stage][2]
        cmd = stage_command(stage, ckpt, folder, backend, photometric, network_every, within_mm, tuple(settings))
        if result.is_file() and not force:
            print(f"[{name}] {stage}: done before ({result}); --force reruns it")
            continue
        if dry_run:
            print(" ".join(cmd))
            continue
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        print(f"[{name}] {stage}: running ({' '.join(Path(c).name if i < 2 else c for i, c in enumerate(cmd))})",
              flush=True)
        with open(base / f"{stage}.log", "w") as log:
            rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
        if rc != 0:
            sys.exit(f"error: [{name}] {stage} failed (exit {rc}); its log: {base / f'{stage}.log'}")
        print(f"[{name}] {stage}: {time.time() - t0:.0f} s", flush=True)


def _diag(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _rule(path: Path) -> dict | None:
    """The shipped stop rule's row of a stop-rule study's ``rules.csv``."""
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["name"].startswith("shipped")]
    return rows[0] if rows else None


def summary_row(base: Path) -> dict[str, str]:
    """The table's cells for the probes under ``base`` ("–" where a probe has not run)."""
    cells: dict[str, str] = {"run": base.name}
    diag = _diag(base / "diag" / "contraction.json")
    if diag:
        med = [v["ratio_median"] for v in diag["translation"].values()]
        p90 = " ".join(f"{v['ratio_p90']:.2f}" for v in diag["translation"].values())
        cells["t ratio median / p90, 5–200 mm"] = f"{min(med):.2f}–{max(med):.2f} / {p90}"
        spur = diag["rotation"].get("1deg", {}).get("spurious_translation_mm_median")
        cells["spurious at 1°"] = "–" if spur is None else f"{spur:.1f} mm"
        m = diag["mixed"]
        cells["mixed"] = f"{m['translation_ratio_median']:.2f} / {m['translation_ratio_p90']:.2f}"
    goal = _diag(base / "goal" / "contraction.json")
    if goal:
        g = goal["goal"]
        cells["goal, moved lamps"] = f"{g['translation_mm_median']:.1f} / {g['translation_mm_p90']:.1f} mm"
    for stage, title in zip(LOOPS, ("loop own", "changed light", "blank", "moved lamps", "hard")):
        r = _rule(base / stage / "rules.csv")
        if r:
            cells[title] = (f"{100 * float(r['success']):.0f} / {100 * float(r['precise']):.0f} %, "
                            f"{float(r['median_t_mm']):.1f} mm")
    return cells


COLUMNS = ("run", "t ratio median / p90, 5–200 mm", "spurious at 1°", "mixed", "goal, moved lamps", "loop own",
           "changed light", "blank", "moved lamps", "hard")


def summary_table(bases: list[Path]) -> str:
    rows = [summary_row(b) for b in bases]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(r.get(c, "–") for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", help="checkpoint to probe: a .ckpt of train.py, a released .pt, or 'shipped'")
    ap.add_argument("--name", help="the run's name (its folder under --out); default: the checkpoint's run folder")
    ap.add_argument("--out", default="outputs/probe", help="where the probes write (default: outputs/probe)")
    ap.add_argument("--stages", nargs="+", default=list(STAGES), choices=list(STAGES), metavar="STAGE",
                    help=f"probes to run, in order (default: all: {' '.join(STAGES)})")
    ap.add_argument("--force", action="store_true", help="rerun stages whose results exist")
    ap.add_argument("--backend", choices=("torch", "onnx", "onnx_int8"), default=None,
                    help="the network's inference path in every probe (default: diagnose.py's torch, the loop's onnx)")
    ap.add_argument("--photometric", type=int, default=None, metavar="N",
                    help="the direct refinement's iterations in every probe (controller.photometric.iterations; "
                    "default: each program's own)")
    ap.add_argument("--network-every", type=int, default=None, metavar="N",
                    help="the loops' controller.tracking.network_every (near the goal the network every N-th "
                    "iteration only; default: the controller's)")
    ap.add_argument("--within-mm", type=float, default=None, metavar="MM",
                    help="the loops' controller.tracking.within_mm (tracked steps only this close to the goal; "
                    "default: the controller's)")
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.FIELD=VALUE",
                    help="any other setting of the loops' controller (stop_rule_study.py --set), e.g. "
                    "--set keyframe_depth.enabled=false; repeatable")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    ap.add_argument("--summary", nargs="+", metavar="NAME", help="only print the table of these runs under --out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.summary:
        missing = [n for n in args.summary if not (out / n).is_dir()]
        if missing:
            sys.exit(f"error: --summary: no probe folder {', '.join(str(out / n) for n in missing)}")
        print(summary_table([out / n for n in args.summary]))
        return 0
    if not args.ckpt:
        ap.error("--ckpt is required (or --summary NAME ...)")
    ckpt = args.ckpt
    if ckpt != "shipped" and not Path(ckpt).is_file():
        sys.exit(f"error: --ckpt {ckpt}: no such file (a .ckpt of train.py, a released .pt, or 'shipped')")
    name = args.name or (Path(ckpt).resolve().parents[1].name if ckpt.endswith(".ckpt") else Path(ckpt).stem)
    run_probes(ckpt, name, out, args.stages, force=args.force, dry_run=args.dry_run, backend=args.backend,
               photometric=args.photometric, network_every=args.network_every, within_mm=args.within_mm,
               settings=tuple(args.set))
    if not args.dry_run:
        table = summary_table([out / name])
        (out / name / "summary.md").write_text(table + "\n")
        print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
