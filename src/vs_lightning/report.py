"""Pipeline report: gather the benchmark runs into one report.

    python -m vs_lightning.report [eval_dir=outputs/evaluate] [train_dir=outputs/train]
                                  [diag_dir=outputs/diagnose] [out_dir=outputs/runs/report]

It reads the pipeline's outputs by default; an ad-hoc run writes into ``outputs/runs/report``,
the DVC pipeline's ``report`` stage into ``outputs/report`` (``out_dir=outputs/report``).

Writes ``metrics.json`` keyed by controller (aggregated over the scenes, with per-scene
entries and the paper_house case), ``headline/`` (the few numbers ``dvc metrics show`` prints:
:mod:`vs_lightning.headline`), ``report.md`` (tables), ``success_by_scene.csv`` (for
``dvc plots``) and the figures (``figures/``): qualitative grid, a trajectory plot, the comparison bar chart,
success per scene and training curves. When ``diag_dir`` holds the estimator contraction
diagnostic (``contraction.json``, from ``diagnose.py``), report.md gets its tables and
``figures/contraction.png``; without it the report is written without them.
"""
from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from vs_lightning.cli import structured_app
from vs_lightning.errors import VSLightningError
from vs_lightning.headline import read_headline, write_headline
from vs_lightning.servo.benchmark.results import results_table


def _load(path: Path) -> dict:
    if not path.is_file():
        raise VSLightningError(f"report: {path} not found; run the evaluate stage first (dvc repro evaluate)")
    m = json.loads(path.read_text())
    if "_meta" in m:
        return {k: v for k, v in m.items() if k != "_meta"}, m["_meta"]
    name = m.get("controller", "controller")
    return {name: m}, {k: m[k] for k in ("tier", "episodes_per_scene", "seed", "robot", "scenes") if k in m}


def _metrics_file(d: Path) -> Path:
    f = d / "metrics_by_controller.json"
    return f if f.is_file() else d / "metrics.json"


def _contraction(diag_dir: Path | None) -> dict | None:
    """The contraction diagnostic's result (``diag_dir/contraction.json``), or None if absent."""
    f = diag_dir / "contraction.json" if diag_dir is not None else None
    if f is None or not f.is_file():
        return None
    try:
        return json.loads(f.read_text())
    except ValueError as exc:
        raise VSLightningError(f"report: {f} is not valid JSON ({exc}); rerun the diagnose stage") from exc


def paper_residual_pct(initial_delta, final_delta) -> float:
    """The House case's residual by our formula, max(|t_final| / |t_initial|, θ_final / θ_initial)
    in %, for Δr vectors ``[tx, ty, tz (mm), rx, ry, rz (deg, extrinsic xyz)]`` (as ``evaluate``
    computes ours from the episode)."""
    import numpy as np

    from vs_lightning.geometry import euler_to_matrix, rotation_angle

    a, b = np.asarray(initial_delta, float), np.asarray(final_delta, float)
    angle = lambda d: float(rotation_angle(euler_to_matrix(np.radians(d[3:]), "xyz")))  # noqa: E731
    return 100 * max(np.linalg.norm(b[:3]) / np.linalg.norm(a[:3]), angle(b) / angle(a))


def _experiment(train_dir: Path) -> str:
    """The training run's ``experiment=`` preset (from its Hydra overrides), else "training"."""
    f = train_dir / ".hydra" / "overrides.yaml"
    if f.is_file():
        for line in f.read_text().splitlines():
            if "experiment=" in line:
                return "experiment=" + line.split("experiment=", 1)[1].strip().strip("'\"")
    return "training run"


def training_status_line(train_metrics: dict, experiment: str) -> str:
    """One line saying which network the CNN rows measure: the training's status and steps.

    A run that stopped before its planned steps (``status`` ``time_limit``: ``max_minutes``
    reached; ``interrupted``; ``failed``; ``non_finite_loss``) is a different, weaker network
    than the preset's, and the line says so in bold."""
    status = str(train_metrics.get("status", "unknown"))
    step, planned = train_metrics.get("global_step"), train_metrics.get("max_steps")
    wall = train_metrics.get("wall_time_s")
    steps = f"{step} of {planned} planned steps" if planned else f"{step} steps"
    minutes = f", {wall / 60:.1f} min" if isinstance(wall, (int, float)) else ""
    line = f"Training ({experiment}): **{status}**, {steps}{minutes}."
    if status != "finished" or (planned and step is not None and int(step) < int(planned)):
        why = {"time_limit": "it reached its time limit (max_minutes)", "interrupted": "it was interrupted",
               "failed": "it failed", "non_finite_loss": "its loss became non-finite"}.get(status, f"status {status}")
        line += (f" **Warning: the CNN below is not the preset's network: {why} at step {step}"
                 + (f" of {planned}" if planned else "") + ".**")
    return line


def _cell(m: dict | None) -> str:
    return f"{100 * m['success_rate']:.0f} / {100 * m['precise_rate']:.0f}" if m and m.get("episodes") else "–"


def _same_lighting(episodes_csv: Path, n: int) -> dict:
    """Per controller: the medium run's episodes with index < ``n`` (the lighting run's poses)."""
    from vs_lightning.servo.benchmark.results import read_rows
    from vs_lightning.servo.runner import summarize

    if not episodes_csv.is_file() or n < 1:
        return {}
    rows = [r for r in read_rows(episodes_csv.parent) if int(r["index"]) < n
            and (r.get("lighting") or "same") == "same"]
    return {c: summarize([r for r in rows if r["controller"] == c]) for c in dict.fromkeys(r["controller"] for r in rows)}


def _breadth_tables(eval_dir: Path, medium: dict, head_tier: str | None = None) -> list[str]:
    """Compact success / precise tables of the optional runs beside the medium headline:
    ``lighting/`` (episode.lighting=mixed: controller × lighting), ``easy/`` and ``hard/``
    (controller × tier, with medium) and ``quadrotor/`` (controller × robot)."""
    lines: list[str] = []
    runs = {}
    for name in ("lighting", "easy", "hard", "quadrotor"):
        f = _metrics_file(eval_dir / name)
        if f.is_file():
            runs[name] = _load(f)
    ctrls = list(medium)
    if "lighting" in runs:
        by, meta = runs["lighting"]
        conds = sorted({lt for m in by.values() for lt in m.get("per_lighting", {})})
        n = next((m["per_lighting"][conds[0]]["episodes"] for m in by.values() if m.get("per_lighting")), 0) if conds else 0
        same = _same_lighting(eval_dir / "medium" / "episodes.csv", int(meta.get("episodes_per_scene") or 0))
        lines += ["", "## Lighting change: success / precise (%) per controller and lighting of the current views", "",
                  f"The desired view under the scene's lights, the current views under other lights "
                  f"(`episode.lighting=mixed`, tier {meta.get('tier')}: episode i of each scene is lit "
                  f"dim, bright, moved, tinted in turn, {n} episodes per cell; definitions in "
                  "`vs_lightning.servo.episodes.LIGHTING`). *same*: the same episodes (same poses) of the headline "
                  "run, unchanged light.", "",
                  "| controller | same | " + " | ".join(conds) + " |", "|---|---|" + "---|" * len(conds)]
        for c in ctrls:
            lines.append(f"| {c} | {_cell(same.get(c))} | "
                         + " | ".join(_cell(by.get(c, {}).get("per_lighting", {}).get(lt)) for lt in conds) + " |")
    head = str(head_tier or "medium")
    tiers = [t for t in ("easy", "hard") if t in runs and t != head]
    if tiers:
        order = [t for t in ("easy", "medium", "hard") if t == head or t in tiers] + ([head] if head not in
                                                                                     ("easy", "medium", "hard") else [])
        lines += ["", "## Tiers: success / precise (%)", "", "| controller | " + " | ".join(order) + " |",
                  "|---|" + "---|" * len(order)]
        for c in ctrls:
            cells = [_cell(medium.get(c)) if t == head else _cell(runs[t][0].get(c)) for t in order]
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
        lines.append("\nEpisodes per scene: " + ", ".join(f"{t} {runs[t][1].get('episodes_per_scene')}" for t in tiers)
                     + f"; {head}: the headline run.")
    if "quadrotor" in runs:
        by, meta = runs["quadrotor"]
        lines += ["", f"## Robots: success / precise (%), {meta.get('tier')} tier", "",
                  "The quadrotor holds roll and pitch level (vx, vy, vz, yaw rate) and its episodes are "
                  f"displaced by yaw only; {meta.get('episodes_per_scene')} episodes per scene.", "",
                  "| controller | free-flying camera | quadrotor |", "|---|---|---|"]
        for c in ctrls:
            lines.append(f"| {c} | {_cell(medium.get(c))} | {_cell(by.get(c))} |")
    return lines


def build_report(eval_dir: Path, train_dir: Path | None, out_dir: Path, diag_dir: Path | None = None,
                 note: str = "") -> dict:
    """Write ``out_dir``'s report of the runs in ``eval_dir`` (and ``diag_dir``); ``train_dir``: the
    training run the CNN rows measure (None: none); ``note``: a line under the header (e.g. which
    weights the CNN rows are, when not a training run's)."""
    medium, meta = _load(_metrics_file(eval_dir / "medium"))  # before anything is written
    paper = {}
    if (eval_dir / "paper_house").is_dir():
        paper, _ = _load(_metrics_file(eval_dir / "paper_house"))
    report = {}
    for name, m in medium.items():
        entry = dict(m)
        if name in paper and "paper_house" in paper[name]:
            entry["paper_house"] = paper[name]["paper_house"]
        report[name] = entry
    train_metrics = {}
    if train_dir is not None and (train_dir / "metrics.json").is_file():
        train_metrics = json.loads((train_dir / "metrics.json").read_text())
    out_dir.mkdir(parents=True, exist_ok=True)
    if train_metrics and "cnn" in report:  # which network the CNN rows measure
        report["cnn"]["training"] = {k: train_metrics.get(k) for k in ("status", "global_step", "max_steps",
                                                                        "wall_time_s", "message")}
    (out_dir / "metrics.json").write_text(json.dumps(report, indent=2))
    write_headline(read_headline(out_dir / "metrics.json", train_dir, diag_dir), out_dir / "headline")

    scenes = sorted({s for m in report.values() for s in m.get("per_scene", {})})
    with (out_dir / "success_by_scene.csv").open("w") as f:
        f.write("scene,controller,success_rate,precise_rate\n")
        for s in scenes:
            for c, m in report.items():
                ps = m.get("per_scene", {}).get(s)
                if ps and ps.get("episodes"):
                    f.write(f"{s},{c},{ps['success_rate']:.4f},{ps['precise_rate']:.4f}\n")

    lines = ["# vs_lightning benchmark report", "",
             f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; tier **{meta.get('tier')}**, "
             f"{meta.get('episodes_per_scene')} episodes per scene, seed {meta.get('seed')}, robot {meta.get('robot')}.", "",
             *([note, ""] if note else []),
             *([training_status_line(train_metrics, _experiment(train_dir)), ""] if train_metrics else []),
             results_table(report)]
    lines += ["", "## Success / precise rate per scene", "", "| scene | " + " | ".join(report) + " |",
              "|---|" + "---|" * len(report)]
    for s in scenes:
        cells = []
        for c in report:
            ps = report[c].get("per_scene", {}).get(s)
            cells.append(f"{100 * ps['success_rate']:.0f} / {100 * ps['precise_rate']:.0f}" if ps and ps.get("episodes") else "–")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    if any("paper_house" in m for m in report.values()):
        lines += ["", "## The paper's House case (final Δr: mm, mm, mm, deg, deg, deg)", "",
                  "| controller | final Δr | residual |", "|---|---|---|"]
        for c, m in report.items():
            ph = m.get("paper_house")
            if ph:
                fd = ", ".join(f"{v:.2f}" for v in ph["final_delta"])
                lines.append(f"| {c} | [{fd}] | {ph['residual_pct']:.1f} % |")
        ph = next(m["paper_house"] for m in report.values() if "paper_house" in m)
        lines.append(f"| paper (ICRA 2017) | [{', '.join(f'{v:.2f}' for v in ph['paper_final_delta'])}] | "
                     f"{paper_residual_pct(ph['initial_delta'], ph['paper_final_delta']):.1f} % |")
        lines.append(f"\nInitial Δr = [{', '.join(f'{v:.1f}' for v in ph['initial_delta'])}].")
    lines += _breadth_tables(eval_dir, report, meta.get("tier"))
    contraction = _contraction(diag_dir)
    if contraction is not None:
        from vs_lightning.servo.contraction import format_tables

        lines += ["", "## Estimator contraction (single estimates, no servo loop)", "",
                  "Error ratio |estimate − truth| / |truth| per displacement size on held-out views "
                  "(`python diagnose.py`; its own seeds, not the benchmark's episodes).", "",
                  format_tables(contraction)]
        if (diag_dir / "contraction.png").is_file():
            lines += ["", "![estimator contraction](figures/contraction.png)"]
    relit = _contraction(diag_dir / "lighting") if diag_dir is not None else None
    if relit is not None:
        from vs_lightning.servo.contraction import format_tables

        lines += ["", "### The same under changed light (current views dim, bright, moved or tinted)", "",
                  "`python diagnose.py lighting=mixed`: the desired view under the scene's own lights, the "
                  "current views under another (view v: dim, bright, moved, tinted in turn).", "",
                  format_tables(relit)]
    refined = _contraction(diag_dir / "refined") if diag_dir is not None else None
    if refined is not None:
        from vs_lightning.servo.contraction import format_tables

        steps = (refined.get("meta", {}).get("photometric") or {}).get("iterations")
        lines += ["", "### The servo loop's estimator: the same views, each estimate refined on the images", "",
                  f"`python diagnose.py photometric.iterations={steps}` (`controller.photometric`, the CNN "
                  "controller's default: Gauss–Newton on the two images with the network's own focal, depth "
                  "and confidence; docs/model.md#the-direct-refinement-stage-4). A ratio above 1 here is mostly an overestimate of "
                  "the motion's size in a good direction, which the loop's gain absorbs.", "",
                  format_tables(refined)]
    keyed = _contraction(diag_dir / "keyframe") if diag_dir is not None else None
    if keyed is not None:
        from vs_lightning.servo.contraction import format_tables

        mm = float(keyed.get("meta", {}).get("keyframe_mm") or 0)
        iterations = (keyed.get("meta", {}).get("photometric") or {}).get("iterations")
        lines += ["", "### ... with the loop's keyframe (its own baseline)", "",
                  f"`python diagnose.py backend=onnx photometric.iterations={iterations} keyframe_mm={mm:g}` "
                  "(`controller.keyframe_depth`, the CNN controller's default: each translated, mixed and goal "
                  f"pair also gets a frame {mm:g} mm from the current camera in a random direction, with its pose "
                  "as the loop's odometry knows it; the network's inverse depths rescaled per image block by the "
                  "photometric cost of warping into it; docs/model.md#keyframe-depth-stage-2). Pure rotations get none.", "",
                  format_tables(keyed)]
    if train_metrics:
        experiment = _experiment(train_dir)
        lines += ["", f"## Training ({experiment})", "", "```", json.dumps(train_metrics, indent=2), "```"]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")

    # figures
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    med = eval_dir / "medium"
    for src, dst in ((med / "qualitative_grid.png", "qualitative_grid.png"), (med / "comparison.png", "comparison.png"),
                     (med / "success_by_scene.png", "success_by_scene.png")):
        if src.is_file():
            shutil.copyfile(src, fig_dir / dst)
    if contraction is not None and (diag_dir / "contraction.png").is_file():
        shutil.copyfile(diag_dir / "contraction.png", fig_dir / "contraction.png")
    traj = sorted((med / "plots").glob("*_cnn_*.png")) or sorted((med / "plots").glob("*.png"))
    if traj:
        shutil.copyfile(traj[0], fig_dir / "trajectory.png")
    curves = train_dir / "csv" / "metrics.csv" if train_dir is not None else None  # its CSVLogger (conf/logger/csv.yaml)
    if curves is not None and curves.is_file():
        try:
            from vs_lightning.viz.plots import training_curves

            training_curves(curves, fig_dir / "training_curves.png")
        except Exception as exc:  # a figure must not fail the report
            print(f"warning: training curves not drawn: {exc}", file=sys.stderr)
    return report


@dataclass
class ReportConfig:
    """``python -m vs_lightning.report key=value ...``"""

    eval_dir: str = "outputs/evaluate"  # the benchmark runs (medium/, paper_house/, lighting/, ...)
    train_dir: str = "outputs/train"  # the training run (metrics.json, curves)
    diag_dir: str = "outputs/diagnose"  # the contraction diagnostic (optional)
    out_dir: str = "outputs/runs/report"  # the pipeline passes out_dir=outputs/report
    debug: bool = False  # our errors with their traceback too


@structured_app("report", ReportConfig)
def main(cfg: ReportConfig) -> None:
    build_report(Path(cfg.eval_dir), Path(cfg.train_dir), Path(cfg.out_dir), Path(cfg.diag_dir))
    print((Path(cfg.out_dir) / "report.md").read_text())


if __name__ == "__main__":
    main()
