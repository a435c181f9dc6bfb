"""The servo benchmark as a plain function: ``evaluate(cfg)`` (the CLI is ``evaluate.py``).

For every scene, the episodes are drawn once (fixed by seed) and every controller runs on the
same ones. Each finished episode is appended to ``episodes.csv`` at once (and its images cached
under ``cache/``), so a killed run keeps what it finished and a rerun skips it.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.benchmark.results import (EPISODES_CSV, VIDEO_CACHE, EpisodeLog, cache_file, results_table,
                                        write_results_csv)



def _controller_cfgs(cfg) -> list:
    """The controller configs to run: one, or ``controller.names`` of ``controller=all`` (whose
    config group composes every controller's config below its name, conf/controller/all.yaml;
    ``names: null``: every one composed there, in its order)."""
    c = cfg.controller
    if c.get("name") != "all":
        return [c]
    known = [k for k in c if k not in ("name", "names")]
    names = known if c.get("names") is None else [str(n) for n in c.names]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise VSLightningError(f"controller.names: unknown controller {unknown[0]!r}; expected some of {known}")
    return [c[name] for name in names]


def make_controller(ccfg):
    """Instantiate a controller config (``_target_`` + kwargs; ``name`` is not passed)."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    d = OmegaConf.to_container(ccfg, resolve=True)  # ${paths...} resolve against the main config
    d.pop("name", None)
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


def _level_camera(cfg) -> bool:
    """Whether the run's robot holds its camera level (the quadrotor: 4 DOF)."""
    from omegaconf import OmegaConf

    from vs_lightning.servo.robots import make_robot

    return make_robot(str(OmegaConf.select(cfg, "robot.name", default="free_flyer"))).dof == 4


def whole_number(cfg, key: str, minimum: int, expected: str) -> int:
    """``cfg[key]`` (a dotted key) as an int ≥ ``minimum``; our error naming the setting for a
    string, a fraction or a bool (``int()`` would truncate 2.5 or fail with a traceback)."""
    from omegaconf import OmegaConf

    value = OmegaConf.select(cfg, key)
    try:
        n = int(value)
        ok = not isinstance(value, bool) and float(value) == n and n >= minimum
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise VSLightningError(f"{key}={value!r}: expected {expected}")
    return n


def _missing_keys(node, prefix: str = "") -> list[str]:
    """The dotted keys of a plain config whose value is the mandatory marker ``???``."""
    if isinstance(node, dict):
        return [k for key, value in node.items() for k in _missing_keys(value, f"{prefix}{key}.")]
    if isinstance(node, list):
        return [k for i, value in enumerate(node) for k in _missing_keys(value, f"{prefix}{i}.")]
    return [prefix[:-1]] if node == "???" else []


def check_settings(cfg) -> RunSelection:
    """Every setting of a benchmark run, checked before anything is built or written: the
    episodes (:meth:`RunSelection.from_config`: tier, episodes, seed, lighting, scene names and
    the mesh file), the camera, ``max_iterations``, the robot (and whether it has a view of
    every scene), the controller configs (the CNN's checkpoint) and the figures' settings (drawn
    after the episodes: a bad value must not wait for them)."""
    from omegaconf import OmegaConf

    from vs_lightning.servo.robots import make_robot
    from vs_lightning.sim.scenes import scene_camera

    missing = _missing_keys(OmegaConf.to_container(cfg, resolve=False))  # ${hydra:...} may not resolve here
    if missing:
        raise VSLightningError(f"evaluate: {', '.join(k + '=...' for k in missing)} required")
    run = RunSelection.from_config(cfg)
    width = whole_number(cfg, "camera.width", 2, "a width of at least 2 pixels")
    height = whole_number(cfg, "camera.height", 2, "a height of at least 2 pixels")
    fovy = cfg.camera.get("fovy_deg")
    if isinstance(fovy, bool) or not isinstance(fovy, (int, float)) or not 1.0 < fovy < 179.0:
        raise VSLightningError(f"camera.fovy_deg={fovy!r}: expected a vertical field of view in (1, 179) degrees")
    scene_camera({"width": width, "height": height, "fovy_deg": float(fovy)})
    whole_number(cfg, "max_iterations", 1, "a positive number of iterations")
    robot = make_robot(str(cfg.robot.name))
    if robot.dof == 4:  # a level camera has no view of these: found only when their turn comes, after the others
        from vs_lightning.sim.vssd import NO_LEVEL_VIEW

        tilted = [name for kind, name in run.scenes if kind != "mesh" and name in NO_LEVEL_VIEW]
        if tilted:
            level = [name for kind, name in run.scenes if kind != "mesh" and name not in NO_LEVEL_VIEW]
            raise VSLightningError(
                f"robot={robot.name}: scene {tilted[0]!r} has no view a level camera can hold (its views look down "
                f"at its content); run it with robot=free_flyer" + (f", or scene.scenes=[{','.join(level)}]" if level else ""))
    for cc in _controller_cfgs(cfg):
        if "_target_" not in cc:
            raise VSLightningError(f"controller config {cc.get('name')!r} has no _target_")
        if cc.get("name") == "cnn":  # a mistyped checkpoint path fails now, not after the ONNX export
            from vs_lightning.models.release import resolve_checkpoint

            try:
                resolve_checkpoint(cc.get("ckpt"), default=cc.get("pipeline_ckpt"), announce=False)
            except VSLightningError as exc:
                raise VSLightningError(f"controller.ckpt: {exc}") from None
    whole_number(cfg, "outputs.plot_episodes", 0, "a whole number ≥ 0")
    whole_number(cfg, "outputs.grid_rows", 0, "a whole number ≥ 0")
    return run


def controller_fingerprints(cfg, ccfgs, controllers) -> dict[str, str]:
    """Per controller: a digest of everything an episode row depends on besides its key —
    the controller's config, the camera, ``max_iterations``, the robot, the package's code and,
    for the CNN, the checkpoint's content."""
    from omegaconf import OmegaConf

    from vs_lightning.provenance import file_digest, source_digest

    code = source_digest()
    shared = {"camera": OmegaConf.to_container(cfg.camera, resolve=True), "max_iterations": int(cfg.max_iterations),
              "robot": str(cfg.robot.name), "code": code}
    out = {}
    for cc, ctrl in zip(ccfgs, controllers):
        d = {**shared, "controller": OmegaConf.to_container(cc, resolve=True)}
        if getattr(ctrl, "checkpoint", None):
            d["checkpoint"] = file_digest(ctrl.checkpoint)
        out[ctrl.name] = hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return out


def _check_resume(out: Path, log: EpisodeLog, cfg, ccfgs, controllers, restart_stale: bool) -> None:
    """A rerun skips finished episodes only if the same code, settings and checkpoint produced
    them (``out/run.json``). Stale rows are an error naming the controller, or, with
    ``restart_stale=true`` (what ``dvc repro`` passes: its outputs persist across runs so a killed
    stage resumes), are dropped with their cached images and run again."""
    path = out / "run.json"
    now = controller_fingerprints(cfg, ccfgs, controllers)
    old = json.loads(path.read_text()).get("fingerprints", {}) if path.is_file() else {}
    stale = sorted(n for n in now if any(r["controller"] == n for r in log.rows) and old.get(n) != now[n])
    if stale and not restart_stale:
        raise VSLightningError(
            f"{out} holds episodes of {', '.join(stale)} run with other code, settings or checkpoint; "
            "use another out_dir, or restart_stale=true to rerun them")
    for name in stale:
        for r in log.rows:
            if r["controller"] == name:
                cache_file(out / "cache", name, r["key"]).unlink(missing_ok=True)
        log.drop(name)
    if stale and (out / "cache" / VIDEO_CACHE).is_file():
        (out / "cache" / VIDEO_CACHE).unlink()
    _write_json(path, {"fingerprints": {**old, **now}})


def _save_cache(cache: Path, res, goal) -> None:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache_file(cache, res.controller, res.key)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, initial=res.images["initial"], desired=res.images["desired"], final=res.images["final"],
                        goal=goal, **{f"trace_{k}": v for k, v in res.traces.items()})
    tmp.replace(path)


def _save_video_frames(cache: Path, res) -> None:
    """``cache/video.npz``: the frames of the run's first episode (the figures step makes the video)."""
    cache.mkdir(parents=True, exist_ok=True)
    tmp = cache / (VIDEO_CACHE + ".tmp.npz")
    np.savez_compressed(tmp, frames=np.stack(res.images["frames"]), desired=res.images["desired"],
                        controller=res.controller, key=res.key)
    tmp.replace(cache / VIDEO_CACHE)


@dataclass(frozen=True)
class RunSelection:
    """Which episodes a benchmark config runs: scenes, tier, episodes per scene, seed, lighting."""

    scenes: list[tuple[str, str]]
    tier: str
    n_episodes: int
    seed: int
    lighting: str

    @classmethod
    def from_config(cls, cfg) -> "RunSelection":
        """Checked before anything loads (bad tier / episodes / seed / lighting / scene fail here)."""
        from vs_lightning.servo.episodes import check_tier, episode_lighting
        from vs_lightning.sim.scenes import check_scenes, scene_list

        tier = "paper_house" if cfg.episode.name == "paper_house" else str(cfg.tier)
        scenes = scene_list(cfg.scene, level_camera=_level_camera(cfg))
        if tier == "paper_house" and scenes != [("vssd", "house")]:
            raise VSLightningError("episode=paper_house runs in scene=vssd/house only")
        if tier != "paper_house":
            check_tier(tier)
        n_eps = 1 if tier == "paper_house" else whole_number(cfg, "episodes", 1, "a positive number of episodes per scene")
        seed = whole_number(cfg, "seed", 0, "a whole number ≥ 0")
        lighting = str(cfg.episode.get("lighting", "same"))
        episode_lighting(lighting, 0)
        check_scenes(cfg.scene, scenes)
        return cls(scenes, tier, n_eps, seed, lighting)

    def keys(self) -> set[str]:
        """The episode keys this run covers (its rows, when an out_dir also holds other runs');
        empty for mesh scenes, whose names come from the file."""
        from vs_lightning.servo.episodes import Episode, episode_lighting

        if any(kind == "mesh" for kind, _ in self.scenes):
            return set()
        return {Episode(name, i, self.tier, self.seed, None, None, 0.0, episode_lighting(self.lighting, i)).key
                for _, name in self.scenes for i in range(self.n_episodes)}


def evaluate(cfg) -> dict[str, Any]:
    """Run the benchmark described by ``cfg`` (conf/evaluate.yaml); returns metrics by controller."""
    from vs_lightning.servo.robots import make_robot

    run = check_settings(cfg)
    out = Path(str(cfg.out_dir))
    robot = make_robot(str(cfg.robot.name))
    out.mkdir(parents=True, exist_ok=True)
    ccfgs = _controller_cfgs(cfg)
    controllers, startup = [], {}
    for cc in ccfgs:
        t0 = time.perf_counter()
        controllers.append(make_controller(cc))
        startup[controllers[-1].name] = time.perf_counter() - t0
    log = EpisodeLog(out / EPISODES_CSV)
    _check_resume(out, log, cfg, ccfgs, controllers, bool(cfg.get("restart_stale", False)))
    _run_episodes(cfg, run, controllers, robot, log, out, startup)
    keys = run.keys()
    rows = [r for r in log.rows if r["tier"] == run.tier and (r["key"] in keys or not keys)]
    metrics_by_ctrl = {c.name: _controller_metrics(c, [r for r in rows if r["controller"] == c.name], run.tier, startup)
                       for c in controllers}
    meta = {"tier": run.tier, "episodes_per_scene": run.n_episodes, "seed": run.seed, "robot": str(cfg.robot.name),
            "lighting": run.lighting, "scenes": [n for _, n in run.scenes], "camera": dict(cfg.camera)}
    if len(controllers) == 1:
        metrics = {**metrics_by_ctrl[controllers[0].name], "controller": controllers[0].name, **meta}
    else:
        metrics = {**metrics_by_ctrl, "_meta": meta}
        _write_json(out / "metrics_by_controller.json", metrics)
        write_results_csv(out / "metrics_by_controller.csv", metrics_by_ctrl)
    _write_json(out / "metrics.json", metrics)
    print(results_table(metrics_by_ctrl))
    print(f"results in {out}")
    return metrics_by_ctrl


def _run_episodes(cfg, run: RunSelection, controllers, robot, log: EpisodeLog, out: Path, startup: dict) -> None:
    """Every (scene, controller, episode) not yet in the log, scene by scene (one renderer each);
    each finished episode is logged and cached at once."""
    from tqdm import tqdm

    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.servo.runner import run_episode
    from vs_lightning.sim.scenes import build_scene

    # with: closing the bar (an error too) ends its line, so an error prints on a line of its own
    with tqdm(total=len(run.scenes) * len(controllers) * run.n_episodes, desc="servo episodes", unit="ep",
              disable=not cfg.get("progress", True)) as bar:
        bar.update(sum(1 for r in log.rows if r["tier"] == run.tier))
        for kind, name in run.scenes:
            renderer = info = episodes = None
            for ctrl, i in [(c, i) for c in controllers for i in range(run.n_episodes)]:
                if renderer is None:
                    renderer, info = build_scene(kind, name, cfg.camera, cfg.scene, int(cfg.get("seed", 0)))
                    episodes = make_episodes(info, renderer, run.tier, run.n_episodes, run.seed, robot, run.lighting)
                ep = episodes[i]
                if (ctrl.name, ep.key) in log.done:
                    continue
                video = bool(cfg.outputs.video) and i == 0 and not (out / "cache" / VIDEO_CACHE).exists()
                t0 = time.perf_counter()
                res = run_episode(renderer, info, ep, ctrl, robot, int(cfg.max_iterations), True, record_frames=video)
                if ctrl.name == "cnn" and "cnn_first_episode_s" not in startup:
                    startup["cnn_first_episode_s"] = time.perf_counter() - t0
                _save_cache(out / "cache", res, ep.T_w_cs[:3, 3])
                if video:
                    _save_video_frames(out / "cache", res)
                log.append(res.row())
                if res.failure:  # one line per failed episode; a bug's traceback goes to errors.log
                    tqdm.write(f"  {res.scene} episode {res.index} {ctrl.name}: {res.failure}")
                if res.error_traceback:
                    with (out / "errors.log").open("a") as f:
                        f.write(f"== {res.scene} episode {res.index} ({res.key}) {ctrl.name}\n{res.error_traceback}\n")
                    tqdm.write(f"  (unexpected: traceback in {out / 'errors.log'})")
                bar.set_postfix_str(f"{name}/{ctrl.name} {'ok' if res.success else 'fail'}")
                bar.update()


def _controller_metrics(ctrl, mine: list[dict], tier: str, startup: dict) -> dict[str, Any]:
    """One controller's summary over its rows, per scene and per lighting; the paper's House case."""
    from vs_lightning.servo.runner import summarize

    m = summarize(mine, startup.get(ctrl.name))
    m["needs"] = "/".join(sorted(ctrl.needs))
    m["per_scene"] = {s: summarize([r for r in mine if r["scene"] == s]) for s in sorted({r["scene"] for r in mine})}
    lights = sorted({r.get("lighting") or "same" for r in mine})
    if lights != ["same"]:
        m["per_lighting"] = {lt: summarize([r for r in mine if (r.get("lighting") or "same") == lt]) for lt in lights}
    if tier == "paper_house" and mine:
        m["paper_house"] = _paper_house_metrics(mine[0])
    if "cnn_first_episode_s" in startup and ctrl.name == "cnn":
        m["startup_first_episode_s"] = startup["cnn_first_episode_s"]
    return m


def _paper_house_metrics(r: dict) -> dict[str, Any]:
    """The House case beside the paper's: initial and final Δr (mm, deg) and the residuals (%)."""
    from vs_lightning.servo.episodes import PAPER_HOUSE_DELTA, PAPER_HOUSE_FINAL

    final = [float(r[f"final_{k}"]) for k in ("tx_mm", "ty_mm", "tz_mm", "rx_deg", "ry_deg", "rz_deg")]
    out = {
        "initial_delta": [1000 * v for v in PAPER_HOUSE_DELTA[:3]] + list(PAPER_HOUSE_DELTA[3:]),
        "final_delta": final,
        "paper_final_delta": [1000 * v for v in PAPER_HOUSE_FINAL[:3]] + list(PAPER_HOUSE_FINAL[3:]),
        "residual_translation_pct": 100 * float(r["final_translation_mm"]) / float(r["initial_translation_mm"]),
        "residual_rotation_pct": 100 * float(r["final_rotation_deg"]) / float(r["initial_rotation_deg"]),
    }
    out["residual_pct"] = max(out["residual_translation_pct"], out["residual_rotation_pct"])
    return out


def _write_json(path: Path, obj) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    tmp.replace(path)
