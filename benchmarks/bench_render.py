"""Render speed: SAPIEN start-up (pipeline compile) and ms per frame in a VSSD scene.

    python benchmarks/bench_render.py [--out outputs/bench/render.json]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="outputs/bench/render.json")
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args()
    t0 = time.perf_counter()
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.vssd import BACKGROUND, build_vssd_scene

    t_import = time.perf_counter() - t0
    rows = []
    first = None
    for w, h in ((128, 96), (160, 120), (256, 192), (512, 384)):
        t1 = time.perf_counter()
        r = Renderer(PinholeCamera.from_fov(w, h, 60.0, 0.02, 80.0), background=BACKGROUND.get("house"))
        info = build_vssd_scene("house", r)
        ep = make_episodes(info, r, "medium", 1, seed=0)[0]
        r.render(ep.T_w_c0)
        if first is None:
            first = time.perf_counter() - t1
        poses = [ep.T_w_c0 @ np.diag([1, 1, 1, 1.0]) for _ in range(args.frames)]
        t2 = time.perf_counter()
        for T in poses:
            r.render(T)
        rows.append({"size": f"{w}x{h}", "ms_per_frame": 1000 * (time.perf_counter() - t2) / args.frames})
    res = {"import_s": t_import, "first_scene_and_render_s": first, "render": rows}
    print(f"import {t_import:.2f} s; first scene + render (pipeline compile) {first:.1f} s")
    print(f"{'size':>10} {'ms/frame':>9}")
    for r_ in rows:
        print(f"{r_['size']:>10} {r_['ms_per_frame']:9.1f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
