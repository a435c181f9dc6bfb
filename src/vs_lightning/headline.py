"""The pipeline's headline: the few numbers ``dvc metrics show`` prints.

The report stage writes them into ``outputs/report/headline/``, one small JSON file per row of
``dvc metrics show``'s table, all rows sharing a few columns:

    <controller>.json            success, precise, final_t_mm, final_r_deg, iterations, house_residual_pct
    training.json                status, steps, max_steps, best_val_pose_err
    contraction[_<run>].json     t_ratio_p90_max, r_ratio_p90_max, contracts_p90

picked from the full results, which stay plain outputs of their stages: the report's
``metrics.json`` (per controller: the headline run, ``evaluate.tier``, over the scenes and per
scene; the House case), the training's ``metrics.json`` and the contraction diagnostic's
``contraction.json`` files (per displacement size and per scene; the summary is the worst p90
error ratio over the sizes). Success and precise are rates (0–1), the final errors medians over
the episodes, iterations their mean, the House residual the paper's case in %. A diagnostic run
that is absent (``diag_dir`` without it) has no row. Six values per controller, four of the
training, three per diagnostic run: ≤ 60 for the benchmark's controllers (``tests/test_headline.py``),
however many scenes, sizes or episodes.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from vs_lightning.errors import VSLightningError

#: a controller's row: headline column → its key in the report's ``metrics.json``
CONTROLLER_COLUMNS = {"success": "success_rate", "precise": "precise_rate",
                      "final_t_mm": "median_translation_error_mm", "final_r_deg": "median_rotation_error_deg",
                      "iterations": "mean_iterations"}
#: the training row: headline column → its key in the training run's ``metrics.json``
TRAINING_COLUMNS = {"status": "status", "steps": "global_step", "max_steps": "max_steps",
                    "best_val_pose_err": "best_model_score"}
#: a diagnostic row: headline column → its key in ``contraction.json``'s ``summary``
CONTRACTION_COLUMNS = {"t_ratio_p90_max": "max_translation_ratio_p90", "r_ratio_p90_max": "max_rotation_ratio_p90",
                       "contracts_p90": "contracts_p90"}
#: the diagnostic runs (the pipeline's diagnose stage): row name → folder below ``diag_dir``
CONTRACTION_RUNS = {"contraction": "", "contraction_lighting": "lighting", "contraction_refined": "refined",
                    "contraction_keyframe": "keyframe"}
#: row names that are not controllers
OTHER_ROWS = ("training", *CONTRACTION_RUNS)


def _read(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise VSLightningError(f"headline: {path} is not valid JSON ({exc}); rerun the stage that wrote it") from exc


def _pick(source: dict, columns: dict[str, str]) -> dict[str, Any]:
    """``columns``' values from ``source`` (missing or null ones left out)."""
    return {col: source[key] for col, key in columns.items() if source.get(key) is not None}


def headline(report: dict, training: dict | None = None, contraction: dict[str, dict] | None = None) -> dict:
    """The headline rows, ``{row name: {column: value}}``, from the report's ``metrics.json``
    (``report``: per controller), the training run's ``metrics.json`` (``training``; None: no
    training row) and the diagnostic's ``contraction.json`` files (``contraction``: keys of
    :data:`CONTRACTION_RUNS`; absent runs have no row)."""
    rows: dict[str, dict] = {}
    for name, m in report.items():
        if name in OTHER_ROWS:
            raise VSLightningError(f"headline: a controller named {name!r} would share a row with the {name} row")
        if not m.get("episodes"):
            continue
        row = _pick(m, CONTROLLER_COLUMNS)
        if (m.get("paper_house") or {}).get("residual_pct") is not None:
            row["house_residual_pct"] = m["paper_house"]["residual_pct"]
        rows[name] = row
    if training:
        rows["training"] = _pick(training, TRAINING_COLUMNS)
    for name, result in (contraction or {}).items():
        if name not in CONTRACTION_RUNS:
            raise VSLightningError(f"headline: unknown diagnostic run {name!r}; "
                                   f"expected one of {list(CONTRACTION_RUNS)}")
        if result:
            rows[name] = _pick(result.get("summary") or {}, CONTRACTION_COLUMNS)
    return {name: row for name, row in rows.items() if row}


def read_headline(report_json: Path, train_dir: Path | None = None, diag_dir: Path | None = None) -> dict:
    """:func:`headline` of the files: the report's ``metrics.json``, ``train_dir/metrics.json``
    and ``diag_dir``'s ``contraction.json`` files (None or absent: no such rows)."""
    report = _read(report_json)
    if report is None:
        raise VSLightningError(f"headline: {report_json} not found; run the report first")
    training = _read(train_dir / "metrics.json") if train_dir is not None else None
    contraction = {} if diag_dir is None else {
        name: _read(diag_dir / sub / "contraction.json") for name, sub in CONTRACTION_RUNS.items()}
    return headline(report, training, contraction)


def write_headline(rows: dict, out_dir: Path) -> list[Path]:
    """Write one ``ROW.json`` per row into ``out_dir`` (emptied first: a controller no longer
    benchmarked leaves no row behind); returns the files."""
    if out_dir.is_dir():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    files = []
    for name, row in rows.items():
        f = out_dir / f"{name}.json"
        f.write_text(json.dumps(row, indent=2) + "\n")
        files.append(f)
    return files


def count_values(rows: dict) -> int:
    """The number of values ``dvc metrics show`` prints for ``rows`` (every scalar)."""
    return sum(count_values(v) if isinstance(v, dict) else int(not isinstance(v, list)) for v in rows.values())
