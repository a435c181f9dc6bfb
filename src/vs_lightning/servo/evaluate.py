"""The servo benchmark as a plain function: ``evaluate(cfg)`` (the CLI is ``evaluate.py``).

For every scene, the episodes are drawn once (fixed by seed) and every controller runs on the
same ones. Each finished episode is appended to ``episodes.csv`` at once (and its images cached
under ``cache/``), so a killed run keeps what it finished and a rerun skips it.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError

CONF_DIR = Path(__file__).resolve().parents[3] / "conf"
CONTROLLER_NAMES = ("cnn", "oracle", "pnp", "photometric", "flow_ibvs")


def _controller_cfgs(cfg) -> list:
    """The controller configs to run: one, or several for ``controller=all``."""
    from omegaconf import OmegaConf

    c = cfg.controller
    if c.get("name") != "all":
        return [c]
    names = list(c.get("names") or CONTROLLER_NAMES)
    out = []
    for name in names:
        path = CONF_DIR / "controller" / f"{name}.yaml"
        if name == "all" or not path.is_file():
            raise VSLightningError(f"controller.names: unknown controller {name!r}; expected some of {list(CONTROLLER_NAMES)}")
        sub = OmegaConf.load(path)
        extra = c.get(name)  # e.g. controller.cnn.ckpt=... overrides inside controller=all
        merged = OmegaConf.merge(sub, extra) if extra is not None else sub
        # resolve ${paths...} interpolations against the main config
        root = OmegaConf.create({"paths": cfg.paths, "controller": merged})
        out.append(root.controller)
    return out


def make_controller(ccfg):
    """Instantiate a controller config (``_target_`` + kwargs; ``name`` is not passed)."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    d = OmegaConf.to_container(ccfg, resolve=True)
    d.pop("name", None)
    for k in CONTROLLER_NAMES:
        d.pop(k, None)
    if "_target_" not in d:
        raise VSLightningError(f"controller config {ccfg.get('name')!r} has no _target_")
    try:
        return instantiate(d)
    except Exception as exc:  # hydra wraps errors: unwrap ours so the message stays clear
        cause = exc
        while cause.__cause__ is not None and not isinstance(cause, VSLightningError):
            cause = cause.__cause__
        if isinstance(cause, VSLightningError):
            raise cause from None
        raise


def _scenes(cfg) -> list[tuple[str, str]]:
    kind = cfg.scene.get("kind", "vssd")
    if kind == "all":
        return [("vssd", s) for s in cfg.scene.scenes]
    if kind == "mesh":
        return [("mesh", str(cfg.scene.path))]
    return [("vssd", cfg.scene.name)]


def build_scene(kind: str, name: str, cfg):
    """Renderer + SceneInfo for a VSSD scene or a user mesh."""
    from vs_lightning.sim.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.vssd import BACKGROUND, build_vssd_scene

    cam = PinholeCamera(int(cfg.camera.width), int(cfg.camera.height), float(cfg.camera.fovy_deg), 0.02, 80.0)
    if kind == "mesh":
        from vs_lightning.sim.mesh_scene import build_mesh_scene, load_mesh_geometry

        sc = cfg.scene
        mesh = load_mesh_geometry(name)  # a bad file fails here, before the renderer starts
        r = Renderer(cam, background=(0.45, 0.5, 0.6))
        return r, build_mesh_scene(name, r, float(sc.get("scale", 1.0)), cam.fovy_deg, str(sc.get("framing", "auto")),
                                   str(sc.get("up", "auto")), int(cfg.get("seed", 0)), mesh=mesh)
    r = Renderer(cam, background=BACKGROUND.get(name))
    return r, build_vssd_scene(name, r)


class EpisodeLog:
    """Append-only ``episodes.csv``; knows which (controller, episode key) pairs are done."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: list[dict] = []
        if path.is_file():
            with path.open(newline="") as f:
                self.rows = list(csv.DictReader(f))
        self.done = {(r["controller"], r["key"]) for r in self.rows}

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


def _save_cache(cache: Path, res, goal) -> None:
    cache.mkdir(parents=True, exist_ok=True)
    name = f"{res.controller}__{res.key.replace('|', '_').replace(':', '_')}.npz"
    tmp = cache / (name + ".tmp.npz")
    np.savez_compressed(tmp, initial=res.images["initial"], desired=res.images["desired"], final=res.images["final"],
                        goal=goal, **{f"trace_{k}": v for k, v in res.traces.items()})
    tmp.replace(cache / name)


def _table(metrics_by_ctrl: dict[str, dict]) -> str:
    head = f"{'controller':<12} {'needs':<26} {'succ%':>6} {'prec%':>6} {'med mm':>8} {'med deg':>8} {'iters':>6} {'ms/it':>7}"
    lines = [head, "-" * len(head)]
    for name, m in metrics_by_ctrl.items():
        if not m.get("episodes"):
            continue
        lines.append(f"{name:<12} {m.get('needs', ''):<26} {100 * m['success_rate']:6.1f} {100 * m['precise_rate']:6.1f} "
                     f"{m['median_translation_error_mm']:8.1f} {m['median_rotation_error_deg']:8.2f} "
                     f"{m['mean_iterations']:6.1f} {m['ms_per_iteration']['total']:7.1f}")
    return "\n".join(lines)


def evaluate(cfg) -> dict[str, Any]:
    """Run the benchmark described by ``cfg`` (conf/evaluate.yaml); returns metrics by controller."""
    from tqdm import tqdm

    from vs_lightning.servo.episodes import PAPER_HOUSE_DELTA, PAPER_HOUSE_FINAL, make_episodes
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import run_episode, summarize

    out = Path(str(cfg.out_dir))
    out.mkdir(parents=True, exist_ok=True)
    tier = "paper_house" if cfg.episode.name == "paper_house" else str(cfg.tier)
    if tier == "paper_house" and _scenes(cfg) != [("vssd", "house")]:
        raise VSLightningError("episode=paper_house runs in scene=vssd/house only")
    n_eps = 1 if tier == "paper_house" else int(cfg.episodes)
    if n_eps < 1:
        raise VSLightningError(f"episodes={cfg.episodes}: expected a positive number of episodes per scene")
    robot = make_robot(str(cfg.robot.name))
    lighting = str(cfg.episode.get("lighting", "same"))
    from vs_lightning.servo.episodes import episode_lighting

    episode_lighting(lighting, 0)  # a bad name fails before anything loads
    for kind, name in _scenes(cfg):
        if kind == "mesh":  # fail on a bad path before the controllers load
            from vs_lightning.sim.mesh_scene import check_mesh_path

            check_mesh_path(name)
    ccfgs = _controller_cfgs(cfg)
    controllers, startup = [], {}
    for cc in ccfgs:
        t0 = time.perf_counter()
        controllers.append(make_controller(cc))
        startup[controllers[-1].name] = time.perf_counter() - t0
    log = EpisodeLog(out / "episodes.csv")
    scenes = _scenes(cfg)
    total = len(scenes) * len(controllers) * n_eps
    bar = tqdm(total=total, desc="servo episodes", unit="ep", disable=not cfg.get("progress", True))
    bar.update(sum(1 for r in log.rows if r["tier"] == tier))
    plotted = 0
    for kind, name in scenes:
        pending = [(c, i) for c in controllers for i in range(n_eps)]
        renderer = info = episodes = None
        for ctrl, i in pending:
            if renderer is None:
                renderer, info = build_scene(kind, name, cfg)
                episodes = make_episodes(info, renderer, tier, n_eps, int(cfg.seed), robot, lighting)
            ep = episodes[i]
            if (ctrl.name, ep.key) in log.done:
                continue
            first = i < int(cfg.outputs.plot_episodes)
            video = bool(cfg.outputs.video) and i == 0 and not (out / "episode.mp4").exists() and not (out / "episode.gif").exists()
            t0 = time.perf_counter()
            res = run_episode(renderer, info, ep, ctrl, robot, int(cfg.max_iterations), True, record_frames=video)
            if ctrl.name == "cnn" and "cnn_first_episode_s" not in startup:
                startup["cnn_first_episode_s"] = time.perf_counter() - t0
            _save_cache(out / "cache", res, ep.T_w_cs[:3, 3])
            if first:
                _episode_outputs(out, res, ep)
                plotted += 1
            if video:
                _video(out, res)
            log.append(res.row())
            if res.failure:  # one line per failed episode; a bug's traceback goes to errors.log
                tqdm.write(f"  {res.scene} episode {res.index} {ctrl.name}: {res.failure}")
            if res.error_traceback:
                with (out / "errors.log").open("a") as f:
                    f.write(f"== {res.scene} episode {res.index} ({res.key}) {ctrl.name}\n{res.error_traceback}\n")
                tqdm.write(f"  (unexpected: traceback in {out / 'errors.log'})")
            bar.set_postfix_str(f"{name}/{ctrl.name} {'ok' if res.success else 'fail'}")
            bar.update()
    bar.close()

    keys = _expected_keys(scenes, tier, n_eps, int(cfg.seed), lighting)
    rows = [r for r in log.rows if r["tier"] == tier and (r["key"] in keys or not keys)]
    metrics_by_ctrl: dict[str, dict] = {}
    for ctrl in controllers:
        mine = [r for r in rows if r["controller"] == ctrl.name]
        m = summarize(mine, startup.get(ctrl.name))
        m["needs"] = "/".join(sorted(ctrl.needs))
        m["per_scene"] = {s: summarize([r for r in mine if r["scene"] == s]) for s in sorted({r["scene"] for r in mine})}
        lights = sorted({r.get("lighting") or "same" for r in mine})
        if lights != ["same"]:
            m["per_lighting"] = {lt: summarize([r for r in mine if (r.get("lighting") or "same") == lt]) for lt in lights}
        if tier == "paper_house" and mine:
            r = mine[0]
            final = [float(r[f"final_{k}"]) for k in ("tx_mm", "ty_mm", "tz_mm", "rx_deg", "ry_deg", "rz_deg")]
            ini_t = float(r["initial_translation_mm"])
            ini_r = float(r["initial_rotation_deg"])
            m["paper_house"] = {
                "initial_delta": [1000 * v for v in PAPER_HOUSE_DELTA[:3]] + list(PAPER_HOUSE_DELTA[3:]),
                "final_delta": final,
                "paper_final_delta": [1000 * v for v in PAPER_HOUSE_FINAL[:3]] + list(PAPER_HOUSE_FINAL[3:]),
                "residual_translation_pct": 100 * float(r["final_translation_mm"]) / ini_t,
                "residual_rotation_pct": 100 * float(r["final_rotation_deg"]) / ini_r,
            }
            m["paper_house"]["residual_pct"] = max(m["paper_house"]["residual_translation_pct"],
                                                   m["paper_house"]["residual_rotation_pct"])
        if "cnn_first_episode_s" in startup and ctrl.name == "cnn":
            m["startup_first_episode_s"] = startup["cnn_first_episode_s"]
        metrics_by_ctrl[ctrl.name] = m
    meta = {"tier": tier, "episodes_per_scene": n_eps, "seed": int(cfg.seed), "robot": str(cfg.robot.name),
            "lighting": lighting,
            "scenes": [n for _, n in scenes], "camera": dict(cfg.camera)}
    if len(controllers) == 1:
        metrics = {**metrics_by_ctrl[controllers[0].name], "controller": controllers[0].name, **meta}
    else:
        metrics = {**metrics_by_ctrl, "_meta": meta}
        (out / "metrics_by_controller.json").write_text(json.dumps(metrics, indent=2))
        _comparison_outputs(out, metrics_by_ctrl)
    _write_json(out / "metrics.json", metrics)
    _grid(out, rows, int(cfg.outputs.grid_rows))
    print(_table(metrics_by_ctrl))
    print(f"results in {out}")
    return metrics_by_ctrl


def _expected_keys(scenes, tier: str, n: int, seed: int, lighting: str) -> set[str]:
    """The episode keys this run covers (its rows, when an out_dir also holds other runs'); empty
    for mesh scenes, whose names come from the file."""
    from vs_lightning.servo.episodes import Episode, episode_lighting

    if any(kind == "mesh" for kind, _ in scenes):
        return set()
    idx = [0] if tier == "paper_house" else range(n)
    return {Episode(name, i, tier, seed, None, None, 0.0, episode_lighting(lighting, i)).key
            for _, name in scenes for i in idx}


def _write_json(path: Path, obj) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    tmp.replace(path)


def _episode_outputs(out: Path, res, ep) -> None:
    try:
        from vs_lightning.viz.plots import plot_episode, save_episode_images
    except ImportError:  # pragma: no cover
        return
    tag = f"{res.scene.replace(':', '_')}_{res.controller}_{res.index:03d}"
    (out / "plots").mkdir(exist_ok=True)
    plot_episode(res, ep.T_w_cs[:3, 3], out / "plots" / f"{tag}.png")
    save_episode_images(res, out / "images", tag)


def _video(out: Path, res) -> None:
    try:
        from vs_lightning.viz.video import episode_video
    except ImportError:  # pragma: no cover
        return
    episode_video(res.images["frames"], res.images["desired"], out / "episode.mp4")


def grid_rows(rows: list[dict], cache_dir: Path, max_rows: int) -> list[tuple[dict, Path]]:
    """Episodes for the qualitative grid, spread over scenes and controllers: each scene in
    turn (round-robin) gives its next episode, the learned controller (``cnn``) first, then
    the others rotated by scene so that every peer appears somewhere. ``rows`` are
    ``episodes.csv`` rows; only episodes with cached images in ``cache_dir`` are used.
    Returns ``(row, cache file)`` pairs."""
    cached: dict[str, dict[str, list]] = {}
    for r in rows:
        f = cache_dir / f"{r['controller']}__{r['key'].replace('|', '_').replace(':', '_')}.npz"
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


def _grid(out: Path, rows: list[dict], max_rows: int) -> None:
    """Qualitative grid from cached episode images (works after a resume too)."""
    try:
        from vs_lightning.viz.plots import qualitative_grid
    except ImportError:  # pragma: no cover
        return
    from types import SimpleNamespace

    chosen = grid_rows(rows, out / "cache", max_rows)
    picked = []
    for r, f in chosen:
        z = np.load(f)
        picked.append(SimpleNamespace(
            scene=r["scene"], controller=r["controller"], index=int(r["index"]),
            success=r["success"] == "True", precise=r["precise"] == "True",
            final_translation_mm=float(r["final_translation_mm"]), final_rotation_deg=float(r["final_rotation_deg"]),
            iterations=int(r["iterations"]), failure=r["failure"],
            images={"initial": z["initial"], "desired": z["desired"], "final": z["final"]}))
    if picked:
        qualitative_grid(picked, out / "qualitative_grid.png", max_rows=max_rows)


def _comparison_outputs(out: Path, metrics_by_ctrl: dict) -> None:
    with (out / "metrics_by_controller.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["controller", "needs", "episodes", "success_rate", "precise_rate", "median_translation_error_mm",
                    "median_rotation_error_deg", "mean_iterations", "ms_render", "ms_estimate", "ms_control", "ms_total"])
        for name, m in metrics_by_ctrl.items():
            if not m.get("episodes"):
                continue
            ms = m["ms_per_iteration"]
            w.writerow([name, m["needs"], m["episodes"], m["success_rate"], m["precise_rate"],
                        m["median_translation_error_mm"], m["median_rotation_error_deg"], m["mean_iterations"],
                        ms["render"], ms["estimate"], ms["control"], ms["total"]])
    try:
        from vs_lightning.viz.plots import bar_chart, success_by_scene_chart
    except ImportError:  # pragma: no cover
        return
    valid = {k: v for k, v in metrics_by_ctrl.items() if v.get("episodes")}
    bar_chart(valid, out / "comparison.png", needs={k: v["needs"] for k, v in valid.items()})
    table = {}
    for c, m in valid.items():
        for s, sm in m["per_scene"].items():
            table.setdefault(s, {})[c] = sm["success_rate"]
    success_by_scene_chart(table, out / "success_by_scene.png")
