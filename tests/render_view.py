"""Render a few frames of one training scene the way the training-set renderer writes them (for
tests/test_render_reproducible.py, which runs this in subprocesses under different CPU settings).

    python tests/render_view.py OUT_DIR

Writes ``OUT_DIR/frame-00000N.{color.png,depth.png,pose.txt}`` through the data set's own
writers (:mod:`vs_lightning.data.files`), ``depth.npy`` (the float32 depth as rendered) and
``poses.npy`` (the float64 poses), and ``repeat.json``: whether rendering each pose a second time
in the same process gave the same pixels.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

#: a room of the training family (index 3 of seed 0), at the CPU preset's 128×96 and the renderer's
#: own near/far planes (vs_lightning.data.render._render_scene)
SCENE_INDEX, SEED, WIDTH, HEIGHT, FOVY_DEG, NEAR_M, FAR_M = 3, 0, 128, 96, 60.0, 0.05, 60.0
FRAMES = 3


def main(out: Path) -> None:
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.data.files import write_color, write_depth, write_pose
    from vs_lightning.data.render import handheld_trajectory
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.training_scenes import build_reachable_training_scene

    out.mkdir(parents=True, exist_ok=True)
    cam = PinholeCamera.from_fov(WIDTH, HEIGHT, FOVY_DEG, near=NEAR_M, far=FAR_M)
    renderer, info = build_reachable_training_scene(lambda: Renderer(cam), SCENE_INDEX, SEED, False)
    poses = handheld_trajectory(info, np.random.default_rng(SEED), FRAMES, 0.05, 2.0)
    depths, repeat = [], True
    for i, T in enumerate(poses):
        rgb, depth = renderer.render(T)
        rgb2, depth2 = renderer.render(T)
        repeat &= bool(np.array_equal(rgb, rgb2) and np.array_equal(depth, depth2))
        write_color(out / f"frame-{i:06d}.color.png", rgb)
        write_depth(out / f"frame-{i:06d}.depth.png", depth)
        write_pose(out / f"frame-{i:06d}.pose.txt", T)
        depths.append(depth)
    np.save(out / "depth.npy", np.stack(depths))
    np.save(out / "poses.npy", np.asarray(poses, np.float64))
    (out / "repeat.json").write_text(json.dumps({"same_pixels_when_rendered_again": repeat}))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
