"""The benchmark's figures, drawn from what the benchmark wrote (the viz step of ``evaluate.py``).

``servo/benchmark/evaluate.py`` writes ``episodes.csv``, ``metrics*.json`` / ``metrics_by_controller.csv``
and, per episode, ``cache/<controller>__<key>.npz`` (initial / desired / final images, the goal
position and the traces; ``cache/video.npz`` holds the frames of the first episode): the layout
of :mod:`vs_lightning.servo.benchmark.results`. This step reads them back and draws, into the same directory:

* ``plots/<scene>_<controller>_<index>.png`` and ``images/`` — Fig.-4-style plots and image sets
  of the first ``plot_episodes`` episodes per scene and controller;
* ``qualitative_grid.png`` — Fig. 3's grid, spread over scenes and controllers;
* ``comparison.png`` and ``success_by_scene.png`` — when several controllers ran;
* ``episode.mp4`` (GIF without ffmpeg) — the first episode.

Callable after the fact (a resumed or copied run):
``python -m vs_lightning.viz.benchmark out_dir=outputs/evaluate/medium``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from vs_lightning.cli import MISSING, structured_app
from vs_lightning.errors import VSLightningError
from vs_lightning.servo.benchmark.results import EPISODES_CSV, VIDEO_CACHE, cache_file, read_rows

__all__ = ["draw_benchmark", "draw_figures", "load_cached_episode", "grid_rows"]

TRACE_PREFIX = "trace_"


def load_cached_episode(row: dict, path: Path) -> SimpleNamespace:
    """An ``episodes.csv`` row and its cache file as the episode result the plots take
    (``scene``, ``controller``, ``index``, outcome fields, ``images``, ``traces``), and its goal
    position ``goal`` (3,) in the world frame."""
    z = np.load(path)
    return SimpleNamespace(
        key=row["key"], scene=row["scene"], controller=row["controller"], index=int(row["index"]),
        success=row["success"] == "True", precise=row["precise"] == "True",
        final_translation_mm=float(row["final_translation_mm"]), final_rotation_deg=float(row["final_rotation_deg"]),
        iterations=int(row["iterations"]), failure=row["failure"],
        images={k: z[k] for k in ("initial", "desired", "final")},
        traces={k[len(TRACE_PREFIX):]: z[k] for k in z.files if k.startswith(TRACE_PREFIX)},
        goal=z["goal"])


def grid_rows(rows: list[dict], cache_dir: Path, max_rows: int) -> list[tuple[dict, Path]]:
    """Episodes for the qualitative grid, spread over scenes and controllers: each scene in
    turn (round-robin) gives its next episode, the learned controller (``cnn``) first, then
    the others rotated by scene so that every peer appears somewhere. ``rows`` are
    ``episodes.csv`` rows; only episodes with cached images in ``cache_dir`` are used.
    Returns ``(row, cache file)`` pairs."""
    cached: dict[str, dict[str, list]] = {}
    for r in rows:
        f = cache_file(cache_dir, r["controller"], r["key"])
        if f.is_file():
            cached.setdefault(r["scene"], {}).setdefault(r["controller"], []).append((r, f))
    queues = []
    for i, by_ctrl in enumerate(cached.values()):
        lead = [n for n in by_ctrl if n == "cnn"]
        rest = [n for n in by_ctrl if n != "cnn"]
        if rest:
            rest = rest[i % len(rest):] + rest[: i % len(rest)]
        order = []
        for k in range(max(len(v) for v in by_ctrl.values())):
            order += [by_ctrl[n][k] for n in lead + rest if k < len(by_ctrl[n])]
        queues.append(order)
    chosen: list[tuple[dict, Path]] = []
    while len(chosen) < max_rows and any(queues):
        for q in queues:
            if q and len(chosen) < max_rows:
                chosen.append(q.pop(0))
    return chosen


def _read_rows(out: Path, keys: set[str] | None, tier: str | None) -> list[dict]:
    path = out / EPISODES_CSV
    if not path.is_file():
        raise VSLightningError(f"{path} not found: run the benchmark first (python evaluate.py out_dir={out})")
    rows = read_rows(out)
    return [r for r in rows if (not keys or r["key"] in keys) and (tier is None or r["tier"] == tier)]


def draw_benchmark(out_dir, plot_episodes: int = 3, grid_rows_max: int = 10, video: bool = True,
                   keys: set[str] | None = None, tier: str | None = None) -> list[Path]:
    """Draw the benchmark's figures into ``out_dir`` (see the module docstring).

    Args:
        out_dir: a benchmark output directory (``episodes.csv``, ``cache/``, metrics).
        plot_episodes: plots and image sets for episodes with index < this, per scene/controller.
        grid_rows_max: rows of the qualitative grid (0: none).
        video: write ``episode.mp4`` from ``cache/video.npz`` if the benchmark recorded it.
        keys, tier: only these episode keys / this tier (a directory may hold other runs' rows
            too); None: all.

    Returns:
        the files written.
    """
    from vs_lightning.viz.plots import bar_chart, plot_episode, qualitative_grid, save_episode_images, success_by_scene_chart

    out = Path(out_dir)
    rows = _read_rows(out, keys, tier)
    cache = out / "cache"
    written: list[Path] = []
    for r in rows:
        f = cache_file(cache, r["controller"], r["key"])
        if int(r["index"]) >= plot_episodes or not f.is_file():
            continue
        res = load_cached_episode(r, f)
        tag = f"{res.scene.replace(':', '_')}_{res.controller}_{res.index:03d}"
        (out / "plots").mkdir(exist_ok=True)
        written.append(plot_episode(res, res.goal, out / "plots" / f"{tag}.png"))
        written += list(save_episode_images(res, out / "images", tag).values())
    if grid_rows_max > 0:
        picked = [load_cached_episode(r, f) for r, f in grid_rows(rows, cache, grid_rows_max)]
        if picked:
            written.append(qualitative_grid(picked, out / "qualitative_grid.png", max_rows=grid_rows_max))
    by_ctrl = out / "metrics_by_controller.json"
    if by_ctrl.is_file():
        metrics = {k: v for k, v in json.loads(by_ctrl.read_text()).items() if k != "_meta" and v.get("episodes")}
        if metrics:
            written.append(bar_chart(metrics, out / "comparison.png", needs={k: v["needs"] for k, v in metrics.items()}))
            table: dict[str, dict[str, float]] = {}
            for c, m in metrics.items():
                for s, sm in m["per_scene"].items():
                    table.setdefault(s, {})[c] = sm["success_rate"]
            written.append(success_by_scene_chart(table, out / "success_by_scene.png"))
    frames = cache / VIDEO_CACHE
    if video and frames.is_file() and not (out / "episode.mp4").exists() and not (out / "episode.gif").exists():
        from vs_lightning.viz.video import episode_video

        z = np.load(frames)
        written.append(episode_video(list(z["frames"]), z["desired"], out / "episode.mp4"))
    return [Path(p) for p in written if p is not None]


def draw_figures(cfg) -> list[Path]:
    """The figures of the benchmark run described by an ``evaluate.py`` config (``cfg.outputs``),
    from what :func:`vs_lightning.servo.benchmark.evaluate.evaluate` wrote into ``cfg.out_dir``: only that
    run's episodes (:meth:`~vs_lightning.servo.benchmark.evaluate.RunSelection.keys`) and tier."""
    from vs_lightning.servo.benchmark.evaluate import RunSelection

    run = RunSelection.from_config(cfg)
    return draw_benchmark(cfg.out_dir, int(cfg.outputs.plot_episodes), int(cfg.outputs.grid_rows),
                          bool(cfg.outputs.video), keys=run.keys(), tier=run.tier)


@dataclass
class FiguresConfig:
    """``python -m vs_lightning.viz.benchmark out_dir=DIR [plot_episodes=3] [grid_rows=10] [video=true]``"""

    out_dir: str = MISSING  # a benchmark output directory (episodes.csv, cache/)
    plot_episodes: int = 3
    grid_rows: int = 10
    video: bool = True
    debug: bool = False


@structured_app("figures", FiguresConfig)
def main(cfg: FiguresConfig) -> None:
    written = draw_benchmark(cfg.out_dir, cfg.plot_episodes, cfg.grid_rows, cfg.video)
    print(f"{len(written)} figure file(s) in {cfg.out_dir}")


if __name__ == "__main__":
    main()
