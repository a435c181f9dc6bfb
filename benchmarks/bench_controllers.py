"""Time per servo iteration of each controller: render / estimate / control, in milliseconds.

Runs a few episodes of one VSSD scene and tier (default: vssd/house, easy, 3 episodes, seed 0,
160×120 camera) with every controller through the benchmark's own episode runner, on a fixed
number of CPU threads (default 2: OpenCV, BLAS and torch are all limited to it). The oracle is
included for reference (its estimate is a pose lookup); ``cnn`` and ``cnn_int8`` (the same
network with int8 convolutions, ``controller.backend=onnx_int8``) only when ``--ckpt`` is given,
both with the default direct refinement (``controller.photometric``); ``cnn_plain`` and
``cnn_int8_plain`` are the same without it (the network's own estimate); ``cnn_everyN`` (e.g.
``cnn_every2``; ``cnn_int8_everyN`` with int8 convolutions) runs the network every N-th iteration near
the goal and the refinement alone between (``controller.tracking.network_every=N``);
``cnn_withinN`` (``cnn_int8_withinN``) has those tracked steps only within N mm of the goal
(``controller.tracking.within_mm=N``); ``cnn_keyframe`` / ``cnn_keyframe_flow`` / ``cnn_no_keyframe``
with ``controller.keyframe_depth`` on (photometric, flow) or off; ``cnn:GROUP.FIELD=VALUE,...`` any
other settings (e.g. ``cnn:photometric.max_pixels=8000,keyframe_depth.clip=4``).
``reset`` (per-episode setup: keypoints of the desired view, interaction matrices, ...) is timed
on its own, outside the loop.

    python benchmarks/bench_controllers.py [outputs/bench/controllers.json] [--scene house]
        [--tier easy] [--episodes 3] [--threads 2] [--ckpt PATH] [--controllers pnp flow_ibvs ...]

Prints a table and writes JSON. Means are over iterations (episodes weighted by their length).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import sys
import time
from pathlib import Path

try:
    import vs_lightning  # noqa: F401
except ImportError:  # running from a checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

DEFAULT_CONTROLLERS = ("oracle", "pnp", "photometric", "flow_ibvs")


def _limit_threads(n: int, with_torch: bool) -> None:
    """Limit OpenCV, BLAS/OpenMP and torch to ``n`` threads (env vars before numpy loads BLAS)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)
    import cv2

    cv2.setNumThreads(n)
    if with_torch:
        import torch

        torch.set_num_threads(n)


def make_controller(name: str, ckpt: str | None = None):
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.controllers import OracleController
    from vs_lightning.servo.classical.flow_ibvs import FlowIBVSController
    from vs_lightning.servo.classical.photometric import PhotometricController
    from vs_lightning.servo.classical.pnp import PnPController

    CLASSICAL_CONTROLLERS = {c.name: c for c in (PnPController, PhotometricController, FlowIBVSController)}

    if name == "oracle":
        return OracleController()
    if name == "cnn":
        return CNNController(ckpt=ckpt)
    if name == "cnn_int8":  # the same network, int8 convolutions (controller.backend=onnx_int8)
        return CNNController(ckpt=ckpt, backend="onnx_int8")
    if name == "cnn_plain":  # the network's own estimate, no direct refinement (controller.photometric.iterations=0)
        return CNNController(ckpt=ckpt, photometric={"iterations": 0})
    if name == "cnn_int8_plain":
        return CNNController(ckpt=ckpt, backend="onnx_int8", photometric={"iterations": 0})
    # controller.tracking: near the goal the network every N-th iteration (everyN), tracked steps only
    # within N mm of the goal (withinN)
    for word, setting, kind in (("every", "network_every", int), ("within", "within_mm", float)):
        for prefix, backend in ((f"cnn_{word}", "onnx"), (f"cnn_int8_{word}", "onnx_int8")):
            if name.startswith(prefix) and name[len(prefix):].isdigit():
                return CNNController(ckpt=ckpt, backend=backend, tracking={setting: kind(name[len(prefix):])})
    if name == "cnn_no_keyframe":  # controller.keyframe_depth.enabled=false
        return CNNController(ckpt=ckpt, keyframe_depth={"enabled": False})
    if name in CLASSICAL_CONTROLLERS:
        return CLASSICAL_CONTROLLERS[name]()
    if name.startswith("cnn:"):  # cnn:GROUP.FIELD=VALUE[,GROUP.FIELD=VALUE...]: any controller setting
        return CNNController(ckpt=ckpt, **controller_settings(name[len("cnn:"):]))
    raise SystemExit(f"unknown controller {name!r}: expected oracle, cnn, cnn_int8, cnn_plain, cnn_int8_plain, "
                     f"cnn_everyN, cnn_int8_everyN, cnn_withinN, cnn_int8_withinN, cnn_no_keyframe, "
                     f" cnn:GROUP.FIELD=VALUE,... or one of {sorted(CLASSICAL_CONTROLLERS)}")


#: the CNN controller's setting groups ``cnn:GROUP.FIELD=VALUE`` may change (vs_lightning.servo.cnn.settings)
SETTING_GROUPS = ("photometric", "tracking", "keyframe_depth")


def controller_settings(text: str) -> dict:
    """``"photometric.max_pixels=8000,keyframe_depth.clip=4"`` → ``{"photometric": {"max_pixels": 8000},
    "keyframe_depth": {"clip": 4}}`` (values read as YAML); a clear ``SystemExit`` otherwise."""
    import re

    import yaml

    groups: dict = {}  # each group's other fields keep their defaults
    for item in filter(None, re.split(r",(?=\w+\.\w+=)", text)):  # a comma before GROUP.FIELD= (lists keep theirs)
        key, eq, value = item.partition("=")
        group, dot, field = key.partition(".")
        if not (eq and dot and field) or group not in SETTING_GROUPS:
            raise SystemExit(f"controller cnn:{text}: {item!r}: expected GROUP.FIELD=VALUE with GROUP one of "
                             f"{', '.join(SETTING_GROUPS)}")
        groups.setdefault(group, {})[field] = yaml.safe_load(value)
    return groups


def measure(name: str, renderer, info, episodes, ckpt: str | None, max_iterations: int) -> dict:
    import numpy as np

    from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_GROUND_TRUTH, NEEDS_INTRINSICS, Observation
    from vs_lightning.servo.robots import FreeFlyer
    from vs_lightning.servo.runner import run_episode

    t0 = time.perf_counter()
    controller = make_controller(name, ckpt)
    construct_s = time.perf_counter() - t0
    results, reset_ms = [], []
    for ep in episodes:
        rgb, depth = renderer.render(ep.T_w_cs)
        obs = Observation(rgb, depth if NEEDS_DEPTH in controller.needs else None,
                          renderer.K if NEEDS_INTRINSICS in controller.needs else None,
                          ep.T_w_cs if NEEDS_GROUND_TRUTH in controller.needs else None)
        t0 = time.perf_counter()
        try:
            controller.reset(obs)
        except Exception:  # the runner records the failure; the reset time still counts
            pass
        reset_ms.append(1000 * (time.perf_counter() - t0))
        with contextlib.redirect_stderr(io.StringIO()):  # the runner prints tracebacks of failed episodes
            results.append(run_episode(renderer, info, ep, controller, FreeFlyer(), max_iterations=max_iterations,
                                       record_images=False))
    its = np.array([max(r.iterations, 0) for r in results], float)
    n = max(its.sum(), 1.0)
    ms = {k: float(sum(getattr(r, f"ms_{k}") * r.iterations for r in results) / n)
          for k in ("render", "estimate", "control")}
    return {
        "controller": name, "needs": sorted(controller.needs), "episodes": len(results),
        "iterations": int(its.sum()), "mean_iterations": float(its.mean()),
        "success_rate": float(np.mean([r.success for r in results])),
        "precise_rate": float(np.mean([r.precise for r in results])),
        "median_final_translation_mm": float(np.median([r.final_translation_mm for r in results])),
        "ms_render": ms["render"], "ms_estimate": ms["estimate"], "ms_control": ms["control"],
        "ms_controller": ms["estimate"] + ms["control"], "ms_total": sum(ms.values()),
        "ms_reset": float(np.mean(reset_ms)), "construct_s": construct_s,
        "failures": [r.failure for r in results if r.failure],
    }


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", default="outputs/bench/controllers.json", help="JSON output path")
    ap.add_argument("--scene", default="house", help="VSSD scene name")
    ap.add_argument("--tier", default="easy")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"))
    ap.add_argument("--fovy", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2, help="CPU threads for OpenCV / BLAS / torch")
    ap.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS))
    ap.add_argument("--ckpt", default=None, help="CNN checkpoint: adds the cnn controller")
    ap.add_argument("--max-iterations", type=int, default=200)
    args = ap.parse_args(argv)

    _limit_threads(args.threads, with_torch=bool(args.ckpt))
    import cv2
    import numpy as np

    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.vssd import BACKGROUND, build_vssd_scene

    # a checkpoint adds the CNN, float and int8 (the int8 graphs' first use calibrates them: construct_s)
    names = list(dict.fromkeys(args.controllers + (["cnn", "cnn_int8"] if args.ckpt and not {"cnn", "cnn_int8"}
                                                   & set(args.controllers) else [])))
    t0 = time.perf_counter()
    renderer = Renderer(PinholeCamera.from_fov(args.size[0], args.size[1], args.fovy, 0.05, 60.0),
                        background=BACKGROUND.get(args.scene))
    info = build_vssd_scene(args.scene, renderer)
    renderer.render(np.eye(4))  # the first render compiles SAPIEN's pipelines
    startup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    episodes = make_episodes(info, renderer, args.tier, args.episodes, args.seed)
    episodes_s = time.perf_counter() - t0

    rows = []
    for name in names:
        rows.append(measure(name, renderer, info, episodes, args.ckpt, args.max_iterations))
        r = rows[-1]
        print(f"  {name}: {r['ms_controller']:.1f} ms/iteration (estimate+control), "
              f"success {r['success_rate']:.0%}", file=sys.stderr, flush=True)

    print(f"vssd/{args.scene}, {args.tier}, {args.episodes} episodes (seed {args.seed}), "
          f"{args.size[0]}x{args.size[1]} camera, {args.threads} threads ({os.cpu_count()} CPUs); ms per iteration")
    header = (f"{'controller':>11} | {'render':>7} | {'estimate':>8} | {'control':>7} | {'est+ctl':>7} | "
              f"{'total':>7} | {'reset':>7} | {'iters':>5} | {'success':>7}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['controller']:>11} | {r['ms_render']:7.1f} | {r['ms_estimate']:8.2f} | {r['ms_control']:7.2f} | "
              f"{r['ms_controller']:7.2f} | {r['ms_total']:7.1f} | {r['ms_reset']:7.1f} | "
              f"{r['mean_iterations']:5.1f} | {r['success_rate']:7.0%}")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "controllers", "scene": f"vssd/{args.scene}", "tier": args.tier, "episodes": args.episodes,
        "seed": args.seed, "camera": {"width": args.size[0], "height": args.size[1], "fovy_deg": args.fovy},
        "threads": args.threads, "cpu_count": os.cpu_count(), "startup_s": startup_s, "episodes_s": episodes_s,
        "ckpt": args.ckpt,
        "python": platform.python_version(), "opencv": cv2.__version__, "numpy": np.__version__,
        "rows": rows,
    }, indent=2) + "\n")
    print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
