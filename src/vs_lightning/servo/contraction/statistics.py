"""The contraction diagnostic's statistics: per pair (:func:`sample_metrics`: error ratios, gain
along the truth, spurious motion), per displacement size and kind (:func:`aggregate`: medians and
p90s), and the headline (:func:`summary`: the worst p90 ratios, whether they stay below 1)."""
from __future__ import annotations

from typing import Any

import numpy as np

from vs_lightning.geometry import matrix_to_axis_angle

__all__ = ["TRANSLATION_SIZES_MM", "ROTATION_SIZES_DEG", "MIXED_TIER", "sample_metrics", "aggregate", "summary"]

#: the pure displacements' sizes, each a row of the tables
TRANSLATION_SIZES_MM = (5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
ROTATION_SIZES_DEG = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0)
#: the mixed displacement's tier (:data:`vs_lightning.servo.episodes.TIERS`)
MIXED_TIER = "medium"


def sample_metrics(T_true: np.ndarray, T_est: np.ndarray) -> dict[str, float]:
    """Per-pair metrics of an estimate ``T_est`` of the true ``T_c_cs`` ``T_true`` (both (4, 4)).

    Ratios whose truth is zero (the translation ratio of a pure rotation, the rotation ratio of
    a pure translation) are NaN; the spurious motion measures the estimate instead."""
    t, t_hat = T_true[:3, 3], T_est[:3, 3]
    w, w_hat = matrix_to_axis_angle(T_true[:3, :3]), matrix_to_axis_angle(T_est[:3, :3])
    nt, nw = float(np.linalg.norm(t)), float(np.linalg.norm(w))
    nan = float("nan")
    return {
        "true_translation_mm": 1000.0 * nt,
        "true_rotation_deg": float(np.degrees(nw)),
        "translation_ratio": float(np.linalg.norm(t_hat - t)) / nt if nt > 0 else nan,
        "translation_gain": float(t_hat @ t) / nt**2 if nt > 0 else nan,
        "rotation_ratio": float(np.linalg.norm(w_hat - w)) / nw if nw > 0 else nan,
        "rotation_gain": float(w_hat @ w) / nw**2 if nw > 0 else nan,
        "estimated_translation_mm": 1000.0 * float(np.linalg.norm(t_hat)),
        "estimated_rotation_deg": float(np.degrees(np.linalg.norm(w_hat))),
    }


def _stat(values, q: float | None = None) -> float | None:
    """Median (``q=None``) or ``q``-th percentile; None for no samples or non-finite values."""
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 0 or not np.all(np.isfinite(v)):
        return None
    return float(np.median(v) if q is None else np.percentile(v, q))


def _size_key(size: float, unit: str) -> str:
    return f"{size:g}{unit}"


def aggregate(samples: list[dict]) -> dict[str, Any]:
    """Statistics per size over ``samples`` (see :func:`contraction_diagnostic`'s return value)."""
    out: dict[str, Any] = {"translation": {}, "rotation": {}}
    for s in TRANSLATION_SIZES_MM:
        m = [x for x in samples if x["kind"] == "translation" and x["size"] == s]
        out["translation"][_size_key(s, "mm")] = {
            "size_mm": s, "n": len(m),
            "ratio_median": _stat(x["translation_ratio"] for x in m),
            "ratio_p90": _stat((x["translation_ratio"] for x in m), 90),
            "gain_median": _stat(x["translation_gain"] for x in m),
            "spurious_rotation_deg_median": _stat(x["estimated_rotation_deg"] for x in m),
        }
    for s in ROTATION_SIZES_DEG:
        m = [x for x in samples if x["kind"] == "rotation" and x["size"] == s]
        out["rotation"][_size_key(s, "deg")] = {
            "size_deg": s, "n": len(m),
            "ratio_median": _stat(x["rotation_ratio"] for x in m),
            "ratio_p90": _stat((x["rotation_ratio"] for x in m), 90),
            "gain_median": _stat(x["rotation_gain"] for x in m),
            "spurious_translation_mm_median": _stat(x["estimated_translation_mm"] for x in m),
        }
    m = [x for x in samples if x["kind"] == "mixed"]
    out["mixed"] = {
        "tier": MIXED_TIER, "n": len(m),
        "translation_mm_median": _stat(x["true_translation_mm"] for x in m),
        "rotation_deg_median": _stat(x["true_rotation_deg"] for x in m),
        "translation_ratio_median": _stat(x["translation_ratio"] for x in m),
        "translation_ratio_p90": _stat((x["translation_ratio"] for x in m), 90),
        "rotation_ratio_median": _stat(x["rotation_ratio"] for x in m),
        "rotation_ratio_p90": _stat((x["rotation_ratio"] for x in m), 90),
        "translation_gain_median": _stat(x["translation_gain"] for x in m),
        "rotation_gain_median": _stat(x["rotation_gain"] for x in m),
    }
    goal = [x for x in samples if x["kind"] == "goal"]
    out["goal"] = _goal_stats(goal)
    lights = sorted({x["lighting"] for x in goal})
    if len(lights) > 1:
        out["goal"]["per_lighting"] = {k: _goal_stats([x for x in goal if x["lighting"] == k]) for k in lights}
    return out


def _goal_stats(m: list[dict]) -> dict[str, Any]:
    """The estimate's size at the goal (no displacement): median and p90 of ``|t̂|`` and ``|θu(R̂)|``."""
    return {"n": len(m),
            "translation_mm_median": _stat(x["estimated_translation_mm"] for x in m),
            "translation_mm_p90": _stat((x["estimated_translation_mm"] for x in m), 90),
            "rotation_deg_median": _stat(x["estimated_rotation_deg"] for x in m),
            "rotation_deg_p90": _stat((x["estimated_rotation_deg"] for x in m), 90)}


def summary(agg: dict) -> dict[str, Any]:
    """Worst p90 ratio over the sizes; ``contracts_p90``: every p90 ratio (mixed included) < 1."""
    tp = [v["ratio_p90"] for v in agg["translation"].values()] + [agg["mixed"]["translation_ratio_p90"]]
    rp = [v["ratio_p90"] for v in agg["rotation"].values()] + [agg["mixed"]["rotation_ratio_p90"]]
    worst = lambda xs: None if any(x is None for x in xs) else max(xs)  # noqa: E731
    wt, wr = worst(tp), worst(rp)
    return {"max_translation_ratio_p90": wt, "max_rotation_ratio_p90": wr,
            "contracts_p90": bool(wt is not None and wr is not None and wt < 1 and wr < 1)}
