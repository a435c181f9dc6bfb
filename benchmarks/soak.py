"""Soak test of the servo benchmark: every controller, every held-out scene, the hard tier, along
three axes — changed lighting, the 4-DOF robot and a user's mesh file.

    python benchmarks/soak.py [--episodes 10] [--tier hard] [--out outputs/soak] [--ckpt shipped]
                              [--scenes house,kitchen,...] [--controllers cnn,oracle,...] [--axes mixed_lighting,...]
                              [--mesh FILE]

The axes (:data:`AXES`), each on every scene of its own (``--episodes`` per scene and controller):

* ``mixed_lighting``: the free-flying camera, the six held-out scenes, ``episode.lighting=mixed``
  (episode i's current views dim, bright, lamps moved, tinted in turn);
* ``quadrotor``: the 4-DOF robot (yaw-only episodes, levelled camera) on the five VSSD scenes
  (the table-top's views look down at the table: no level view, ``vssd.NO_LEVEL_VIEW``);
* ``mesh``: ``scene=mesh`` on a user's file (``--mesh``; default: the textured y-up GLB with
  node transforms that tests/mesh_files.py writes), lighting mixed.

Defaults: 5 controllers × (6 + 5 + 1) scenes × 10 episodes = 600 episodes. Each (axis, scene) is
one ``evaluate`` call in this process, into ``OUT/<axis>/<scene>/`` (resumable: a rerun skips
finished episodes), so a leak across scenes, renderers and controllers shows in the resident
memory measured after each. Writes ``soak.json``: episodes, failures by reason, unexpected
exceptions (``unexpected error`` rows, tracebacks in each ``errors.log``, and any exception out
of ``evaluate``), failures without a reason, RSS after each scene and its peak, the wall time.
Exit status 1 if any exception was unexpected, any failure had no reason, or the memory grew by
more than ``--max-growth-mb`` from the end of the first scene to the end.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import threading
import time
import traceback
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the held-out scenes (conf/scene/all.yaml) and the controllers (conf/controller/all.yaml)
SCENES = ("house", "kitchen", "outdoor", "office", "objects", "tabletop")
CONTROLLERS = ("cnn", "oracle", "pnp", "photometric", "flow_ibvs")
#: axis → the evaluate.py overrides it adds (scene=mesh also gets scene.path)
AXES = {
    "mixed_lighting": ["robot=free_flyer", "episode.lighting=mixed"],
    "quadrotor": ["robot=quadrotor"],
    "mesh": ["robot=free_flyer", "episode.lighting=mixed"],
}


class RSSSampler(threading.Thread):
    """Resident set size (MB) of this process, sampled every ``period`` s (for the peak)."""

    def __init__(self, period: float = 1.0):
        super().__init__(daemon=True)
        import psutil

        self._proc, self.period, self.samples = psutil.Process(), period, []
        self._halt = threading.Event()

    def rss_mb(self) -> float:
        return self._proc.memory_info().rss / 2**20

    def run(self) -> None:
        while not self._halt.is_set():
            self.samples.append((time.time(), self.rss_mb()))
            self._halt.wait(self.period)

    def stop(self) -> None:
        self._halt.set()
        self.join()


def _reason(failure: str) -> str:
    """Failure reasons grouped: the method's own messages keep their first words only."""
    if failure.startswith("controller error: "):
        msg = failure[len("controller error: "):]
        return "controller error: " + msg.split(":")[0] + ": " + " ".join(msg.split(":", 1)[-1].split()[:4]) + " …"
    return failure


def default_mesh(folder: Path) -> Path:
    """A user's mesh file in a real format: tests/mesh_files.py's textured y-up GLB (node
    transforms, embedded textures)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from mesh_files import write_object_glb

    return write_object_glb(Path(folder) / "statue.glb")


def scene_overrides(axis: str, scene: str, mesh: Path | None) -> list[str]:
    if axis == "mesh":
        return ["scene=mesh", f"scene.path={mesh}"]
    return ["scene=all", f"scene.scenes=[{scene}]"]


def soak(out: Path, episodes: int = 10, tier: str = "hard", ckpt: str = "shipped", scenes=SCENES,
         controllers=CONTROLLERS, axes=tuple(AXES), mesh: str | Path | None = None, camera=(160, 120),
         log=print) -> dict:
    """Run the soak into ``out`` (module docstring); returns what ``OUT/soak.json`` holds, which
    is rewritten after every scene (``"complete": false`` until the last): a run stopped early,
    e.g. by a time limit, still leaves its numbers."""
    from hydra import compose, initialize_config_dir

    from vs_lightning.servo.cnn import settings as _cnn_settings  # noqa: F401 - stores controller/cnn_settings

    from vs_lightning.servo.benchmark.evaluate import check_settings, evaluate
    from vs_lightning.sim.vssd import NO_LEVEL_VIEW

    out = Path(out)
    if "mesh" in axes and mesh is None:
        mesh = default_mesh(Path(tempfile.mkdtemp(prefix="soak_mesh_")))
    runs = {}  # (axis, scene) → its config, every one checked before the first episode
    for axis in axes:
        axis_scenes = [s for s in scenes if not (axis == "quadrotor" and s in NO_LEVEL_VIEW)]
        for scene in ["mesh"] if axis == "mesh" else axis_scenes:
            overrides = [*scene_overrides(axis, scene, mesh), *AXES[axis], "controller=all",
                         f"controller.names=[{','.join(controllers)}]", f"controller.cnn.ckpt={ckpt}", f"tier={tier}",
                         f"episodes={episodes}", f"out_dir={out / axis / scene}", "outputs.video=false",
                         "outputs.plot_episodes=0", f"camera.width={camera[0]}", f"camera.height={camera[1]}",
                         f"paths.root_dir={ROOT}", "progress=false"]
            with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
                cfg = compose("evaluate", overrides=overrides)
            runs[axis, scene] = cfg, check_settings(cfg).keys()
    if not runs:
        raise SystemExit(f"error: nothing to run: the quadrotor has no level view of {', '.join(scenes)}")
    sampler = RSSSampler()
    start_mb = sampler.rss_mb()
    sampler.start()
    t0 = time.time()
    rows, per_scene, escaped = [], [], []
    for (axis, scene), (cfg, keys) in runs.items():
        t_scene = time.time()
        try:
            evaluate(cfg)
        except Exception:  # noqa: BLE001 - the soak counts it and goes on with the next scene
            escaped.append({"axis": axis, "scene": scene, "traceback": traceback.format_exc()})
        # this run's rows (a resumed out_dir may hold other runs'; a mesh run's keys come from the file)
        mine = [dict(r, axis=axis) for r in _read_rows(Path(str(cfg.out_dir)) / "episodes.csv")
                if r["tier"] == tier and (not keys or r["key"] in keys)]
        rows += mine
        rss = sampler.rss_mb()
        per_scene.append({"axis": axis, "scene": scene, "episodes": len(mine), "rss_mb": round(rss, 1),
                          "failed": sum(r["success"] != "True" for r in mine),
                          "unexpected": sum(r["failure"].startswith("unexpected error") for r in mine),
                          "seconds": round(time.time() - t_scene, 1)})
        s = per_scene[-1]
        log(f"{axis:<15} {scene:<9} {s['episodes']:4d} episodes {s['failed']:4d} failed {s['unexpected']:2d} unexpected"
            f"  RSS {rss:7.1f} MB  {s['seconds']:6.1f} s", flush=True)
        result = _summary(rows, per_scene, escaped, sampler, start_mb, time.time() - t0, tier, mesh if "mesh" in axes
                          else None, complete=len(per_scene) == len(runs))
        _write_json(out / "soak.json", result)
    sampler.stop()
    return result


def _summary(rows, per_scene, escaped, sampler, start_mb, wall, tier, mesh, complete) -> dict:
    mem = [m for _, m in sampler.samples]
    by_ctrl = Counter(r["controller"] for r in rows)
    unexpected = [r for r in rows if r["failure"].startswith("unexpected error")]
    return {
        "command": "python benchmarks/soak.py " + " ".join(sys.argv[1:]),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "complete": complete,
        "tier": tier, "mesh": str(mesh) if mesh else None,
        "episodes": len(rows),
        "episodes_per_axis": dict(Counter(r["axis"] for r in rows)),
        "episodes_per_controller": dict(by_ctrl),
        "episodes_per_lighting": dict(Counter(r.get("lighting") or "same" for r in rows)),
        "success_rate": {c: round(sum(r["success"] == "True" for r in rows if r["controller"] == c) / n, 3)
                         for c, n in by_ctrl.items()},
        "failures_by_reason": dict(Counter(_reason(r["failure"]) for r in rows if r["failure"]).most_common()),
        "failures_without_reason": sum(1 for r in rows if r["success"] != "True" and not r["failure"]),
        "unexpected_exceptions": len(unexpected) + len(escaped),
        "exceptions_out_of_evaluate": escaped,
        "rss_mb": {"start": round(start_mb, 1), "after_first_scene": per_scene[0]["rss_mb"],
                   "end": per_scene[-1]["rss_mb"], "peak": round(max(mem or [start_mb]), 1)},
        "per_scene": per_scene,
        "wall_s": round(wall, 1),
        "note": "episodes resumed from an earlier run are counted but not re-timed" if wall < len(rows) * 0.05 else "",
    }


def _write_json(path: Path, obj) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    tmp.replace(path)


def _read_rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _names(text: str, known, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise SystemExit(f"error: --{what}={text!r}: expected some of {', '.join(known)}")
    return names


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=10, help="per scene, controller and axis (default 10: 600 in all)")
    ap.add_argument("--tier", default="hard")
    ap.add_argument("--out", default="outputs/soak")
    ap.add_argument("--ckpt", default="shipped", help="the cnn controller's checkpoint (default: the shipped model)")
    ap.add_argument("--scenes", default=",".join(SCENES), help="the VSSD scenes of the lighting and quadrotor axes")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--axes", default=",".join(AXES))
    ap.add_argument("--mesh", default=None, help="the mesh axis' file (default: a textured GLB, tests/mesh_files.py)")
    ap.add_argument("--max-growth-mb", type=float, default=200.0)
    args = ap.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"error: --episodes={args.episodes}: expected at least 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = soak(out, args.episodes, args.tier, args.ckpt, _names(args.scenes, SCENES, "scenes"),
                  _names(args.controllers, CONTROLLERS, "controllers"), _names(args.axes, AXES, "axes"), args.mesh)
    print(json.dumps({k: v for k, v in result.items() if k != "per_scene"}, indent=2))
    rss = result["rss_mb"]
    growth = rss["end"] - rss["after_first_scene"]
    ok = result["unexpected_exceptions"] == 0 and result["failures_without_reason"] == 0 and growth <= args.max_growth_mb
    print(f"soak {'passed' if ok else 'FAILED'}: {result['episodes']} episodes, {result['unexpected_exceptions']} "
          f"unexpected exceptions, {result['failures_without_reason']} failures without a reason, RSS "
          f"{rss['after_first_scene']:.0f} MB after the first scene → {rss['end']:.0f} MB at the end "
          f"(peak {rss['peak']:.0f} MB), {result['wall_s']:.0f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
