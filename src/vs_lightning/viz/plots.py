"""Static figures: one episode's traces (paper Fig. 4), qualitative grids (paper Fig. 3), benchmark
bar charts and training curves.

Every function writes one file (or a few, for :func:`save_episode_images`) and returns its path.
matplotlib is imported inside the functions and figures are drawn on an explicit Agg canvas
(``matplotlib.figure.Figure`` + ``FigureCanvasAgg``), so nothing here needs a display, switches
the global backend or leaves figures in pyplot's registry.
"""
from __future__ import annotations

import csv
import math
import textwrap
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

IMAGE_COLUMNS = ("initial", "desired", "final", "|initial − desired|", "|final − desired|")

# qualitative_grid layout, in pixels
GRID_LABEL_W = 200
GRID_TITLE_H = 24
GRID_GAP = 4
GRID_MARGIN = 4
GRID_DPI = 100


# ----------------------------------------------------------------------------------------------
# helpers


def _figure(figsize, dpi=100):
    """A headless matplotlib Figure on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _prepare(path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _save(fig, path, dpi=100, **kwargs) -> Path:
    path = _prepare(path)
    fig.savefig(path, dpi=dpi, **kwargs)
    return path


def to_uint8_rgb(img) -> np.ndarray:
    """H×W×3 uint8 from uint8/float (0–1 or 0–255) grey, RGB or RGBA input."""
    a = np.asarray(img)
    if a.ndim == 2:
        a = a[..., None]
    if a.shape[-1] == 1:
        a = np.repeat(a, 3, axis=-1)
    elif a.shape[-1] == 4:
        a = a[..., :3]
    if a.dtype != np.uint8:
        a = a.astype(np.float64)
        if a.size and np.nanmax(a) <= 1.0:
            a = a * 255.0
        a = np.clip(np.nan_to_num(a), 0, 255).round().astype(np.uint8)
    return np.ascontiguousarray(a)


def resize(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """Resize a uint8 image to height×width (area averaging when shrinking, bilinear otherwise)."""
    img = to_uint8_rgb(img)
    if img.shape[:2] == (height, width):
        return img
    try:
        import cv2

        shrink = height < img.shape[0] and width < img.shape[1]
        return cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    except ImportError:  # nearest neighbour
        rows = np.minimum((np.arange(height) + 0.5) * img.shape[0] / height, img.shape[0] - 1).astype(int)
        cols = np.minimum((np.arange(width) + 0.5) * img.shape[1] / width, img.shape[1] - 1).astype(int)
        return img[rows][:, cols]


def resize_to_height(img: np.ndarray, height: int) -> np.ndarray:
    """Resize keeping the aspect ratio."""
    img = to_uint8_rgb(img)
    h, w = img.shape[:2]
    return resize(img, height, max(1, int(round(w * height / h))))


def abs_diff(a, b, stretch: bool = False) -> np.ndarray:
    """Per-channel |a − b| as uint8 RGB (b resized to a's size if they differ).

    Raw by default (a difference of d grey levels is shown as d, so small residuals look dark, as
    in the paper's error images); with ``stretch`` the image is scaled so its maximum is 255.
    """
    a = to_uint8_rgb(a)
    b = to_uint8_rgb(b)
    if b.shape[:2] != a.shape[:2]:
        b = resize(b, *a.shape[:2])
    d = np.abs(a.astype(np.int16) - b.astype(np.int16))
    if stretch:
        m = d.max()
        if m > 0:
            d = d * (255.0 / m)
    return np.clip(d, 0, 255).astype(np.uint8)


def _imwrite(path, img) -> Path:
    import imageio.v3 as iio

    path = _prepare(path)
    iio.imwrite(path, to_uint8_rgb(img))
    return path


def _spans_decades(y, decades: float = 2.0) -> bool:
    y = np.asarray(y, dtype=np.float64)
    y = y[np.isfinite(y) & (y > 0)]
    return y.size > 1 and y.max() / y.min() >= 10.0 ** decades


def _positive(y) -> bool:
    y = np.asarray(y, dtype=np.float64)
    return bool(np.any(np.isfinite(y) & (y > 0)))


def _no_data(ax, text="no data"):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.5")


def _trace(result, name, width=None) -> np.ndarray:
    t = getattr(result, "traces", None) or {}
    a = np.asarray(t.get(name, []), dtype=np.float64)
    if width is not None:
        a = a.reshape(-1, width) if a.size else np.zeros((0, width))
    return a.reshape(-1) if width is None else a


def _outcome(result) -> str:
    if getattr(result, "precise", False):
        out = "precise"
    elif getattr(result, "success", False):
        out = "success"
    else:
        out = "failed" + (f" ({result.failure})" if getattr(result, "failure", "") else "")
    return out


def _episode_label(result) -> str:
    return f"{result.scene} / {result.controller} / episode {result.index}"


# ----------------------------------------------------------------------------------------------
# episode figure (paper Fig. 4)


def plot_episode(result, goal_position, path, dpi: int = 100) -> Path:
    """:func:`episode_figure` saved as PNG at ``path``."""
    return _save(episode_figure(result, goal_position, dpi), path, dpi)


def episode_figure(result, goal_position, dpi: int = 100):
    """2×3 figure of one episode: translational velocity (mm/iter), rotational velocity (deg/iter),
    photometric error (log scale when it spans ≥ 2 decades), translation error (mm, log),
    rotation error (deg, log) per iteration, and the 3-D camera trajectory with its start (green
    dot), end (blue cross) and the goal (red star)."""
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    goal = np.asarray(goal_position, dtype=np.float64).reshape(3)
    twist = _trace(result, "twist", 6)
    pos = _trace(result, "position", 3)
    fig = _figure((16, 9), dpi)
    axes = [fig.add_subplot(2, 3, i) for i in range(1, 6)]
    ax3 = fig.add_subplot(2, 3, 6, projection="3d")

    it = np.arange(len(twist))
    for ax, block, scale, unit, names in (
            (axes[0], twist[:, :3], 1000.0, "mm/iter", ("$v_x$", "$v_y$", "$v_z$")),
            (axes[1], twist[:, 3:], 180.0 / math.pi, "deg/iter", (r"$\omega_x$", r"$\omega_y$", r"$\omega_z$"))):
        if len(block):
            for k, (name, colour) in enumerate(zip(names, ("tab:red", "tab:green", "tab:blue"))):
                ax.plot(it, scale * block[:, k], color=colour, label=name, lw=1.2)
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.legend(loc="best", fontsize=8)
        else:
            _no_data(ax)
        ax.set_xlabel("iteration")
        ax.set_ylabel(unit)
    axes[0].set_title("translational velocity")
    axes[1].set_title("rotational velocity")

    for ax, name, title, unit, force_log in (
            (axes[2], "photometric", "photometric error", "mean squared grey-level error", False),
            (axes[3], "t_err_mm", "translation error", "mm", True),
            (axes[4], "r_err_deg", "rotation error", "deg", True)):
        y = _trace(result, name)
        if len(y):
            ax.plot(np.arange(len(y)), y, color="k", lw=1.2)
            if (force_log and _positive(y)) or _spans_decades(y):
                ax.set_yscale("log")
        else:
            _no_data(ax)
        ax.set_title(title)
        ax.set_xlabel("iteration")
        ax.set_ylabel(unit)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)

    if len(pos):
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="tab:blue", lw=1.2, label="camera")
        ax3.scatter(*pos[0], color="tab:green", s=50, label="start", depthshade=False)
        ax3.scatter(*pos[-1], color="tab:blue", marker="x", s=50, label="end", depthshade=False)
    ax3.scatter(*goal, color="red", marker="*", s=200, label="goal", depthshade=False)
    pts = np.vstack([pos, goal[None]]) if len(pos) else goal[None]
    centre = 0.5 * (pts.min(0) + pts.max(0))
    half = max(0.5 * float(np.max(pts.max(0) - pts.min(0))), 1e-3)
    ax3.set_xlim(centre[0] - half, centre[0] + half)
    ax3.set_ylim(centre[1] - half, centre[1] + half)
    ax3.set_zlim(centre[2] - half, centre[2] + half)
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("camera trajectory (world)")
    ax3.legend(loc="upper left", fontsize=8)

    fig.suptitle(f"{_episode_label(result)} — {_outcome(result)}: "
                 f"{result.final_translation_mm:.1f} mm, {result.final_rotation_deg:.2f}° "
                 f"after {result.iterations} iterations", fontsize=12)
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.07, top=0.9, wspace=0.3, hspace=0.35)
    return fig


# ----------------------------------------------------------------------------------------------
# images


def _episode_panels(result, stretch: bool = False) -> list[np.ndarray]:
    """[initial, desired, final, |initial − desired|, |final − desired|] as uint8 RGB."""
    im = result.images
    missing = [k for k in ("initial", "desired", "final") if k not in im or im[k] is None]
    if missing:
        raise ValueError(f"episode {result.key!r} has no {', '.join(missing)} image(s) "
                         f"(run it with record_images=True)")
    ini, des, fin = (to_uint8_rgb(im[k]) for k in ("initial", "desired", "final"))
    return [ini, des, fin, abs_diff(ini, des, stretch), abs_diff(fin, des, stretch)]


def save_episode_images(result, out_dir, prefix: str | None = None, stretch: bool = False) -> dict[str, Path]:
    """Write ``{prefix}_{initial,desired,final,diff_initial,diff_final}.png`` into ``out_dir``.

    The difference images are the raw per-channel absolute differences |image − desired| (not
    contrast-stretched, like the paper's) unless ``stretch`` is true, which scales each so its
    maximum is 255. ``prefix`` defaults to ``{scene}_{controller}_{index:03d}``. Returns
    {name: path} for the five files.
    """
    if prefix is None:
        prefix = f"{result.scene}_{result.controller}_{int(result.index):03d}"
    names = ("initial", "desired", "final", "diff_initial", "diff_final")
    out_dir = Path(out_dir)
    return {name: _imwrite(out_dir / (f"{prefix}_{name}.png" if prefix else f"{name}.png"), img)
            for name, img in zip(names, _episode_panels(result, stretch))}


def _select_rows(results: Sequence, max_rows: int) -> list:
    """Up to ``max_rows`` results with images, taken round-robin over scenes (order kept)."""
    with_images = [r for r in results if getattr(r, "images", None)
                   and all(r.images.get(k) is not None for k in ("initial", "desired", "final"))]
    by_scene: dict[str, list] = {}
    for r in with_images:
        by_scene.setdefault(r.scene, []).append(r)
    chosen, queues = [], [list(v) for v in by_scene.values()]
    while len(chosen) < max_rows and any(queues):
        for q in queues:
            if q and len(chosen) < max_rows:
                chosen.append(q.pop(0))
    return chosen


def grid_size(n_rows: int, cell_h: int, cell_w: int) -> tuple[int, int]:
    """(height, width) in pixels of a :func:`qualitative_grid` image."""
    width = GRID_LABEL_W + len(IMAGE_COLUMNS) * cell_w + (len(IMAGE_COLUMNS) - 1) * GRID_GAP + GRID_MARGIN
    height = GRID_TITLE_H + n_rows * cell_h + (n_rows - 1) * GRID_GAP + GRID_MARGIN
    return height, width


def qualitative_grid(results: Iterable, path, max_rows: int = 10, height: int = 128,
                     stretch: bool = False) -> Path:
    """Paper Fig. 3: one row per episode — initial | desired | final | |initial − desired| |
    |final − desired| — with column titles and a row label (scene, controller, episode, final
    errors, outcome in green/red).

    Rows are taken round-robin over scenes (at most ``max_rows``; results without images are
    skipped). Every image is resized to ``height`` pixels keeping its aspect ratio and centred in
    a cell as wide as the widest one, so episodes of different image sizes line up. The PNG is
    exactly :func:`grid_size` ``(rows, height, cell_w)`` pixels. Difference images are raw unless
    ``stretch``.
    """
    rows = _select_rows(list(results), max_rows)
    if not rows:
        raise ValueError("qualitative_grid: no results with initial/desired/final images")
    panels = [[resize_to_height(p, height) for p in _episode_panels(r, stretch)] for r in rows]
    cell_w = max(p.shape[1] for row in panels for p in row)
    n = len(rows)
    H, W = grid_size(n, height, cell_w)
    mosaic_h, mosaic_w = H - GRID_TITLE_H - GRID_MARGIN, W - GRID_LABEL_W - GRID_MARGIN
    mosaic = np.full((mosaic_h, mosaic_w, 3), 255, np.uint8)
    for i, row in enumerate(panels):
        y0 = i * (height + GRID_GAP)
        for j, p in enumerate(row):
            x0 = j * (cell_w + GRID_GAP) + (cell_w - p.shape[1]) // 2
            mosaic[y0:y0 + height, x0:x0 + p.shape[1]] = p

    fig = _figure((W / GRID_DPI, H / GRID_DPI), GRID_DPI)
    fig.patch.set_facecolor("white")
    ax = fig.add_axes((GRID_LABEL_W / W, GRID_MARGIN / H, mosaic_w / W, mosaic_h / H))
    ax.imshow(mosaic, interpolation="nearest", aspect="auto")
    ax.set_axis_off()
    px = 72.0 / GRID_DPI  # points per pixel
    for j, title in enumerate(IMAGE_COLUMNS):
        xc = GRID_LABEL_W + j * (cell_w + GRID_GAP) + cell_w / 2
        fig.text(xc / W, 1 - (GRID_TITLE_H / 2) / H, title, ha="center", va="center",
                 fontsize=min(10.0, 0.6 * GRID_TITLE_H * px, cell_w / 9 * px * 1.6))
    for i, r in enumerate(rows):
        yc = GRID_TITLE_H + i * (height + GRID_GAP) + height / 2
        lines = [str(r.scene), f"{r.controller} #{r.index}",
                 f"{r.final_translation_mm:.1f} mm, {r.final_rotation_deg:.2f}°"]
        label_pt = 8.0
        for _ in range(3):  # shrink the font until the wrapped label fits the row
            chars = max(8, int((GRID_LABEL_W - 10) / (0.62 * label_pt / px)))
            wrapped = [w for line in lines + [_outcome(r)] for w in textwrap.wrap(line, chars) or [""]]
            label_pt = max(4.0, min(8.0, height / len(wrapped) / 1.25 * px))
        fig.text(6 / W, 1 - yc / H, "\n".join(wrapped), ha="left", va="center", fontsize=label_pt,
                 color="darkgreen" if r.success else "darkred")
    return _save(fig, path, GRID_DPI)


# ----------------------------------------------------------------------------------------------
# benchmark charts

BAR_METRICS = (
    ("success_rate", "success (%)", 100.0),
    ("precise_rate", "precise (%)", 100.0),
    ("median_translation_error_mm", "median translation error (mm)", 1.0),
    ("median_rotation_error_deg", "median rotation error (deg)", 1.0),
    ("ms_per_iteration.total", "time per iteration (ms)", 1.0),
)


def _lookup(d: Mapping, key: str) -> float:
    """``d["a"]["b"]`` for key "a.b" (or a flat "a.b"/"a/b" key); NaN if absent."""
    if key in d:
        v = d[key]
    elif key.replace(".", "/") in d:
        v = d[key.replace(".", "/")]
    else:
        v = d
        for part in key.split("."):
            if not isinstance(v, Mapping) or part not in v:
                return float("nan")
            v = v[part]
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _colours(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def _annotate(ax, bars, values, fmt="{:.1f}"):
    for b, v in zip(bars, values):
        text = "n/a" if not np.isfinite(v) else fmt.format(v)
        y = b.get_height() if np.isfinite(v) else ax.get_ylim()[0]
        ax.annotate(text, (b.get_x() + b.get_width() / 2, y), xytext=(0, 2), textcoords="offset points",
                    ha="center", va="bottom", fontsize=7)


def bar_chart(metrics_by_controller: Mapping[str, Mapping], path, needs: Mapping[str, str] | None = None,
              title: str | None = None, dpi: int = 100) -> Path:
    """:func:`bar_figure` saved as PNG at ``path``."""
    return _save(bar_figure(metrics_by_controller, needs, title, dpi), path, dpi)


def bar_figure(metrics_by_controller: Mapping[str, Mapping], needs: Mapping[str, str] | None = None,
               title: str | None = None, dpi: int = 100):
    """One subplot per metric (units differ): success and precise rate (%), median translation
    (mm) and rotation (deg) error, ms per iteration (``ms_per_iteration.total``), one coloured bar
    per controller. ``metrics_by_controller`` maps a controller name to its ``summarize`` dict
    (rates as fractions 0–1); missing metrics show as "n/a". ``needs`` (name → e.g.
    "images/intrinsics/depth") is added under the controller names on the x axis. Error panels
    use a log axis when they span ≥ 2 decades."""
    names = list(metrics_by_controller)
    if not names:
        raise ValueError("bar_chart: no controllers")
    needs = needs or {}
    labels = [f"{n}\n({needs[n]})" if needs.get(n) else n for n in names]
    colours = _colours(len(names))
    m = len(BAR_METRICS)
    fig = _figure((max(3.0, 0.55 * len(names) + 1.6) * m, 4.6), dpi)
    x = np.arange(len(names))
    for k, (key, ylabel, scale) in enumerate(BAR_METRICS):
        ax = fig.add_subplot(1, m, k + 1)
        vals = np.array([_lookup(metrics_by_controller[n], key) * scale for n in names])
        bars = ax.bar(x, np.nan_to_num(vals, nan=0.0), color=colours, width=0.7)
        if scale == 100.0:
            ax.set_ylim(0, 110)
        elif _spans_decades(vals):
            ax.set_yscale("log")
        _annotate(ax, bars, vals, "{:.0f}" if scale == 100.0 else "{:.3g}")
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=45 if len(names) > 3 else 0,
                           ha="right" if len(names) > 3 else "center", fontsize=7)
        ax.set_title(ylabel, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def success_by_scene_chart(table: Mapping[str, Mapping[str, float]], path, title: str | None = None,
                           dpi: int = 100) -> Path:
    """:func:`success_by_scene_figure` saved as PNG at ``path``."""
    return _save(success_by_scene_figure(table, title, dpi), path, dpi)


def success_by_scene_figure(table: Mapping[str, Mapping[str, float]], title: str | None = None, dpi: int = 100):
    """Grouped bars: one group per scene, one bar per controller, height = success rate.

    ``table[scene][controller]`` is a fraction in [0, 1], drawn as %; a controller missing from a
    scene leaves a gap."""
    scenes = list(table)
    if not scenes:
        raise ValueError("success_by_scene_chart: empty table")
    controllers: list[str] = []
    for s in scenes:
        for c in table[s]:
            if c not in controllers:
                controllers.append(c)
    colours = _colours(len(controllers))
    fig = _figure((max(6.0, 0.35 * len(scenes) * max(len(controllers), 1) + 2.5), 4.5), dpi)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(scenes))
    for k, c in enumerate(controllers):
        vals = np.array([100.0 * float(table[s].get(c, np.nan)) for s in scenes])
        bars = ax.bar(x - 0.4 + (k + 0.5) * width, np.nan_to_num(vals, nan=0.0), width, color=colours[k], label=c)
        if len(scenes) * len(controllers) <= 40:
            _annotate(ax, bars, vals, "{:.0f}")
    ax.set_xticks(x)
    ax.set_xticklabels(scenes, rotation=30 if len(scenes) > 4 else 0, ha="right" if len(scenes) > 4 else "center")
    ax.set_ylim(0, 110)
    ax.set_ylabel("success (%)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncol=min(len(controllers), 4), loc="upper center", bbox_to_anchor=(0.5, -0.15)
              if len(scenes) > 4 else (0.5, 1.0), frameon=False)
    ax.set_title(title or "success rate by scene")
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------------------------
# training curves


def _read_metrics_csv(metrics_csv) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], str]:
    """{column: (x, y)} with finite values only; x is step (else epoch, else row number)."""
    with open(metrics_csv, newline="") as f:
        rows = list(csv.DictReader(f))

    def num(v):
        try:
            x = float(v)
        except (TypeError, ValueError):
            return float("nan")
        return x

    cols = list(rows[0].keys()) if rows else []
    xname = next((c for c in ("step", "global_step", "epoch") if c in cols), None)
    xs = np.array([num(r.get(xname)) if xname else i for i, r in enumerate(rows)], dtype=np.float64)
    if xname is None or not np.any(np.isfinite(xs)):
        xs, xname = np.arange(len(rows), dtype=np.float64), "row"
    out = {}
    for c in cols:
        if c in ("step", "global_step", "epoch") or c is None:
            continue
        y = np.array([num(r.get(c)) for r in rows], dtype=np.float64)
        ok = np.isfinite(y) & np.isfinite(xs)
        if ok.any():
            out[c] = (xs[ok], y[ok])
    return out, xname


def training_curves(metrics_csv, path, dpi: int = 100) -> Path:
    """Loss and validation errors vs step from a Lightning CSVLogger ``metrics.csv``.

    Panels: every column containing "loss" (log axis when it spans ≥ 2 decades); translation
    errors (columns with "trans"); rotation errors (columns with "rot"); flow end-point errors
    (columns with "epe", only if present); and, only if present, any other numeric columns
    (lr, accuracy, …). Empty cells / NaN rows are skipped per column
    and missing columns just leave a panel with "no data"."""
    series, xname = _read_metrics_csv(metrics_csv)
    groups = {"loss": [], "translation error": [], "rotation error": [], "flow end-point error (px)": [],
              "other": []}
    for c in series:
        low = c.lower()
        if "epe" in low:
            groups["flow end-point error (px)"].append(c)
        elif "loss" in low:
            groups["loss"].append(c)
        elif "trans" in low:
            groups["translation error"].append(c)
        elif "rot" in low:
            groups["rotation error"].append(c)
        else:
            groups["other"].append(c)
    # the flow panel only for flow-supervised runs, "other" only when there is something in it
    panels = [g for g in groups if groups[g] or g in ("loss", "translation error", "rotation error")]
    fig = _figure((5.0 * len(panels), 4.0), dpi)
    for k, g in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        if not groups[g]:
            _no_data(ax)
        for c in groups[g]:
            x, y = series[c]
            order = np.argsort(x, kind="stable")
            ax.plot(x[order], y[order], marker="o" if len(x) < 50 else None, ms=3, lw=1.2, label=c)
        if groups[g]:
            if _spans_decades(np.concatenate([series[c][1] for c in groups[g]])):
                ax.set_yscale("log")
            ax.legend(fontsize=7)
        ax.set_title(g)
        ax.set_xlabel(xname)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"training curves — {Path(metrics_csv).parent.name or Path(metrics_csv).name}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi)
