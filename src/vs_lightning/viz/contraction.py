"""The contraction diagnostic's figure: error ratio against displacement size
(:func:`contraction_figure`, ``contraction.png`` beside the run's ``contraction.json``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["contraction_figure"]


def contraction_figure(result: dict, path: str | Path, dpi: int = 110) -> Path:
    """Two panels, error ratio vs displacement size (log x): pure translation (mm) and pure
    rotation (degrees). Median line with a median–p90 band, thin per-scene medians, the mixed
    medium-tier displacement as a diamond at its median size (bar up to its p90) and a dashed
    line at ratio 1 (no motion). The y axis stops at 3: larger ratios are drawn at the top edge,
    a clipped median with its value."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.5, 4.6), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    mx = result["mixed"]
    nan = lambda v: np.nan if v is None else v  # noqa: E731
    panels = [
        ("translation", "size_mm", "pure translation size (mm)", "translation error ratio |t̂ − t| / |t|",
         mx["translation_mm_median"], mx["translation_ratio_median"], mx["translation_ratio_p90"]),
        ("rotation", "size_deg", "pure rotation size (°)", "rotation error ratio |θû − θu| / |θu|",
         mx["rotation_deg_median"], mx["rotation_ratio_median"], mx["rotation_ratio_p90"]),
    ]
    scene_colours = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#17becf", "#937860", "#da8bc3"]
    for ax, (kind, size_key, xlabel, ylabel, mx_size, mx_med, mx_p90) in zip(axes, panels):
        rows = list(result[kind].values())
        x = np.array([r[size_key] for r in rows], float)
        med = np.array([nan(r["ratio_median"]) for r in rows], float)
        p90 = np.array([nan(r["ratio_p90"]) for r in rows], float)
        finite = np.concatenate([med, p90, [nan(mx_p90)]])
        finite = finite[np.isfinite(finite)]
        top = float(np.clip(1.1 * finite.max(), 1.25, 3.0)) if finite.size else 1.25
        clip = lambda v: np.minimum(v, top)  # noqa: E731
        for i, (scene, a) in enumerate(result.get("per_scene", {}).items()):
            ys = np.array([nan(r["ratio_median"]) for r in a[kind].values()], float)
            ax.plot(x, clip(ys), color=scene_colours[i % len(scene_colours)], lw=0.9, alpha=0.55, label=scene)
        ax.fill_between(x, clip(med), clip(p90), color="k", alpha=0.15, lw=0, label="median … p90")
        ax.plot(x, clip(med), "k-o", lw=2, ms=4, label="median (all scenes)")
        if mx_size is not None and mx_med is not None:
            ax.errorbar([mx_size], [min(mx_med, top)], yerr=[[0], [max(min(nan(mx_p90), top) - min(mx_med, top), 0)]],
                        fmt="D", color="#c03030", ms=7, capsize=3, label=f"mixed ({mx['tier']} tier)")
        ax.axhline(1.0, color="k", ls="--", lw=1)
        ax.text(0.99, 1.0, "no motion (1) ", transform=ax.get_yaxis_transform(), va="bottom", ha="right", fontsize=8,
                color="0.25", zorder=1)  # under the data
        ax.axhline(0.0, color="0.6", ls=":", lw=1)
        for xi, yi in zip(x, med):
            if np.isfinite(yi) and yi > top:  # a clipped median: its value, just under the top edge
                ax.plot([xi], [top], marker="^", color="k", ms=6, clip_on=False)
                ax.annotate(f"{yi:.1f}", (xi, top), textcoords="offset points", xytext=(7, -11), ha="left",
                            fontsize=7, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
        ax.set_xscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([f"{v:g}" for v in x])
        ax.minorticks_off()
        ax.set_xlim(x[0] / 1.3, max(x[-1], mx_size or 0) * 1.3)
        ax.set_ylim(-0.03 * top, top)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    meta = result["meta"]
    fig.suptitle(f"Estimator contraction: {result['estimator']} — {len(meta['scenes'])} scenes × "
                 f"{meta['views_per_scene']} views, camera {meta['camera']['width']}×{meta['camera']['height']}  "
                 "(< 1: PBVS shrinks the error)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
