"""What a benchmark run writes, in one place: the writer (``servo/benchmark/evaluate.py``), the figures
step (``viz/benchmark.py``) and the report (``report.py``) all read the layout from here.

An output directory holds:

* ``episodes.csv`` — one row per finished episode (:class:`EpisodeLog`, append-only);
* ``cache/<controller>__<key>.npz`` — per episode, its initial / desired / final images, its goal
  position and its traces (:func:`cache_file`);
* ``cache/video.npz`` — the frames of the run's first episode (:data:`VIDEO_CACHE`);
* ``metrics.json``, ``metrics_by_controller.json`` / ``.csv`` — the summary per controller
  (:func:`controller_results`, :func:`results_table`).
"""
from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["EPISODES_CSV", "VIDEO_CACHE", "cache_file", "EpisodeLog", "read_rows", "RESULT_FIELDS",
           "controller_results", "results_table", "write_results_csv"]

EPISODES_CSV = "episodes.csv"
VIDEO_CACHE = "video.npz"


def cache_file(cache_dir: Path, controller: str, key: str) -> Path:
    """``cache/<controller>__<key>.npz``: one episode's initial / desired / final images, its goal
    position and its traces (``trace_<name>``), for the figures (``viz/benchmark.py``)."""
    return Path(cache_dir) / f"{controller}__{key.replace('|', '_').replace(':', '_')}.npz"


class EpisodeLog:
    """Append-only ``episodes.csv``; knows which (controller, episode key) pairs are done."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: list[dict] = []
        if path.is_file():
            with path.open(newline="") as f:
                self.rows = list(csv.DictReader(f))
        self.done = {(r["controller"], r["key"]) for r in self.rows}

    def drop(self, controller: str) -> None:
        """Remove a controller's rows (rewrites the file atomically)."""
        keep = [r for r in self.rows if r["controller"] != controller]
        if len(keep) == len(self.rows):
            return
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            if keep:
                w = csv.DictWriter(f, fieldnames=list(keep[0]))
                w.writeheader()
                w.writerows(keep)
        tmp.replace(self.path)
        self.rows = keep
        self.done = {(r["controller"], r["key"]) for r in keep}

    def append(self, row: dict) -> None:
        new = not self.path.is_file() or self.path.stat().st_size == 0
        if self.rows and list(row) != list(self.rows[0]):
            row = {k: row.get(k, "") for k in self.rows[0]}
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)
            f.flush()
        self.rows.append({k: str(v) for k, v in row.items()})
        self.done.add((row["controller"], row["key"]))


def read_rows(out_dir: Path) -> list[dict]:
    """The rows of ``out_dir/episodes.csv`` (strings, as written); [] when there is none."""
    path = Path(out_dir) / EPISODES_CSV
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


#: the columns of ``metrics_by_controller.csv``, one row per controller that ran
RESULT_FIELDS = ("controller", "needs", "episodes", "success_rate", "precise_rate", "median_translation_error_mm",
                 "median_rotation_error_deg", "mean_iterations", "ms_render", "ms_estimate", "ms_control", "ms_total")


def controller_results(metrics_by_ctrl: dict[str, dict]) -> list[dict]:
    """One flat dict (:data:`RESULT_FIELDS`) per controller with episodes, from the summaries of
    :func:`vs_lightning.servo.runner.summarize` (rates in [0, 1], errors in mm and degrees,
    milliseconds per iteration)."""
    out = []
    for name, m in metrics_by_ctrl.items():
        if not m.get("episodes"):
            continue
        ms = m["ms_per_iteration"]
        out.append({"controller": name, "needs": m.get("needs", ""), "episodes": m["episodes"],
                    "success_rate": m["success_rate"], "precise_rate": m["precise_rate"],
                    "median_translation_error_mm": m["median_translation_error_mm"],
                    "median_rotation_error_deg": m["median_rotation_error_deg"],
                    "mean_iterations": m["mean_iterations"], "ms_render": ms["render"], "ms_estimate": ms["estimate"],
                    "ms_control": ms["control"], "ms_total": ms["total"]})
    return out


def results_table(metrics_by_ctrl: dict[str, dict]) -> str:
    """The results per controller as a Markdown table (what ``evaluate.py`` prints and the
    report shows): needs, success and precise rates, median final errors, iterations and
    ms/iteration (render / estimate / control)."""
    lines = ["| controller | needs | success | precise | median t (mm) | median r (deg) | iterations "
             "| ms/iter (render / estimate / control) |", "|---|---|---|---|---|---|---|---|"]
    for r in controller_results(metrics_by_ctrl):
        lines.append(f"| {r['controller']} | {r['needs']} | {100 * r['success_rate']:.0f} % | "
                     f"{100 * r['precise_rate']:.0f} % | {r['median_translation_error_mm']:.1f} | "
                     f"{r['median_rotation_error_deg']:.2f} | {r['mean_iterations']:.1f} | {r['ms_total']:.1f} "
                     f"({r['ms_render']:.1f} / {r['ms_estimate']:.1f} / {r['ms_control']:.1f}) |")
    return "\n".join(lines)


def write_results_csv(path: Path, metrics_by_ctrl: dict[str, dict]) -> None:
    """``metrics_by_controller.csv``: :func:`controller_results` as CSV."""
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(RESULT_FIELDS))
        w.writeheader()
        w.writerows(controller_results(metrics_by_ctrl))
