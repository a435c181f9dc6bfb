"""The contraction diagnostic's outputs: markdown tables (:func:`format_tables`) and the files of
a run (:func:`write_outputs`: ``contraction.json`` and ``samples.csv``; the figure is
:func:`vs_lightning.viz.contraction.contraction_figure`)."""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["format_tables", "write_outputs"]


def _fmt(x, spec: str) -> str:
    return "–" if x is None else format(x, spec)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def format_tables(result: dict) -> str:
    """Markdown: a legend line, the pure-translation table, the pure-rotation table, the mixed
    table, the goal table (the estimate at no displacement) and the per-scene table of median
    error ratios."""
    tr, ro, mx, meta = result["translation"], result["rotation"], result["mixed"], result["meta"]
    cam = meta["camera"]
    lines = [f"Estimator **{result['estimator']}**: {len(meta['scenes'])} scenes × {meta['views_per_scene']} views, "
             f"seed {meta['seed']}, camera {cam['width']}×{cam['height']}"
             + (f", current views lit {meta['lighting']}" if meta.get("lighting", "same") != "same" else "")
             + ". Error ratio 0 = oracle, "
             "1 = no motion; PBVS shrinks the error at a size when the ratio is < 1.", ""]
    lines += _md_table(["pure translation", *(f"{v['size_mm']:g} mm" for v in tr.values())], [
        ["translation error ratio (median)", *(_fmt(v["ratio_median"], ".3f") for v in tr.values())],
        ["p90", *(_fmt(v["ratio_p90"], ".3f") for v in tr.values())],
        ["gain ⟨t̂,t⟩/‖t‖² (median)", *(_fmt(v["gain_median"], ".3f") for v in tr.values())],
        ["spurious rotation (°)", *(_fmt(v["spurious_rotation_deg_median"], ".2f") for v in tr.values())],
    ])
    lines.append("")
    lines += _md_table(["pure rotation", *(f"{v['size_deg']:g}°" for v in ro.values())], [
        ["rotation error ratio (median)", *(_fmt(v["ratio_median"], ".3f") for v in ro.values())],
        ["p90", *(_fmt(v["ratio_p90"], ".3f") for v in ro.values())],
        ["spurious translation (mm)", *(_fmt(v["spurious_translation_mm_median"], ".1f") for v in ro.values())],
    ])
    lines.append("")
    lo_t, hi_t = (100 * x for x in meta["mixed"]["translation_m"])
    lo_r, hi_r = meta["mixed"]["rotation_deg"]
    lines += _md_table([f"mixed ({mx['tier']} tier: {lo_t:g}–{hi_t:g} cm, {lo_r:g}–{hi_r:g}°; n={mx['n']})",
                        "median", "p90", "gain (median)"], [
        ["translation error ratio", _fmt(mx["translation_ratio_median"], ".3f"),
         _fmt(mx["translation_ratio_p90"], ".3f"), _fmt(mx["translation_gain_median"], ".3f")],
        ["rotation error ratio", _fmt(mx["rotation_ratio_median"], ".3f"),
         _fmt(mx["rotation_ratio_p90"], ".3f"), _fmt(mx["rotation_gain_median"], ".3f")],
    ])
    lines.append("")
    goal = result.get("goal")
    if goal and goal["n"]:
        lit = meta.get("lighting", "same")
        per = goal.get("per_lighting", {})
        label = "same light (the same render)" if lit == "same" else ("all" if per else lit)
        rows = [[k, str(g["n"]), _fmt(g["translation_mm_median"], ".1f"), _fmt(g["translation_mm_p90"], ".1f"),
                 _fmt(g["rotation_deg_median"], ".2f"), _fmt(g["rotation_deg_p90"], ".2f")]
                for k, g in [(label, goal), *per.items()]]
        lines += _md_table(["at the goal (no displacement): the estimate", "n", "‖t̂‖ mm (median)", "p90",
                            "‖θ̂‖ ° (median)", "p90"], rows)
        lines.append("")
    ps = result.get("per_scene", {})
    header = ["median error ratio per scene", *(f"{s:g} mm" for s in meta["translation_sizes_mm"]),
              *(f"{s:g}°" for s in meta["rotation_sizes_deg"]), "mixed t", "mixed r",
              "goal ‖t̂‖ mm"]
    rows = []
    for scene, a in ps.items():
        rows.append([scene, *(_fmt(v["ratio_median"], ".2f") for v in a["translation"].values()),
                     *(_fmt(v["ratio_median"], ".2f") for v in a["rotation"].values()),
                     _fmt(a["mixed"]["translation_ratio_median"], ".2f"), _fmt(a["mixed"]["rotation_ratio_median"], ".2f"),
                     _fmt(a.get("goal", {}).get("translation_mm_median"), ".1f")])
    lines += _md_table(header, rows)
    return "\n".join(lines)


def _clean(obj):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_outputs(result: dict, out_dir: str | Path) -> dict[str, Path]:
    """Write ``contraction.json`` (everything but the per-pair samples) and ``samples.csv`` (one row
    per image pair) into ``out_dir``. Returns the paths by name (``png``: where the figure goes,
    :func:`vs_lightning.viz.contraction.contraction_figure`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "contraction.json", "csv": out / "samples.csv", "png": out / "contraction.png"}
    summary = {k: v for k, v in result.items() if k != "samples"}
    tmp = paths["json"].with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_clean(summary), indent=2))
    tmp.replace(paths["json"])
    samples = result.get("samples", [])
    if samples:
        with paths["csv"].open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(samples[0]))
            w.writeheader()
            for s in samples:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in s.items()})
    return paths
