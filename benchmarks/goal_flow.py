"""Where does the network see motion at the goal? The contraction diagnostic's goal pair, per pixel.

For each of the diagnostic's desired views (its own seed space: the same views as
``python diagnose.py seed=…``, never the benchmark's episodes) the current camera sits exactly at
the goal and only the light differs (``--lighting``, as ``episode.lighting``). Any flow the
network predicts there is what it reads as motion under that change of light; the pose its
least-squares head makes of it is the false fixed point a servo run settles at.

    python benchmarks/goal_flow.py --ckpt shipped --scenes kitchen tabletop house objects --views 3 --out outputs/goal_flow.png

Prints per pair the estimated translation (mm) and the flow's mean and maximum (1/4-grid cells)
and writes one figure row per pair: desired view, current view, their difference, the flow's
size (current → desired) and the head's confidence. Needs a network with the split servo graphs
(the rigid-flow models, e.g. the shipped one).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))


def goal_pairs(ckpt: str, scenes: list[str], views: int, lighting: str, seed: int, width: int, height: int):
    """One dict per (scene, view): images, flow (2, h, w), confidence (h, w), pose (7,)."""
    from vs_lightning.errors import VSLightningError
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator
    from vs_lightning.models.release import resolve_checkpoint
    from vs_lightning.servo.contraction import view_rng
    from vs_lightning.servo.episodes import LIGHTING, sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    if lighting not in LIGHTING or lighting == "same":
        raise VSLightningError(f"--lighting {lighting!r}: expected one of {', '.join(k for k in LIGHTING if k != 'same')}")
    est = OnnxPoseEstimator.from_checkpoint(resolve_checkpoint(ckpt)[0])
    if not est.split:
        raise VSLightningError(f"{ckpt}: not a rigid-flow network (no flow or confidence maps to show)")
    cam = SimpleNamespace(width=width, height=height, fovy_deg=60.0)
    out = []
    for scene in scenes:
        renderer, info = build_scene(builtin_kind(scene), scene, cam)
        for view in range(views):
            T_w_cs, _ = sample_desired(info, renderer, view_rng(seed, scene, view))  # the diagnostic's views
            desired, _ = renderer.render(T_w_cs)
            renderer.set_lighting(**LIGHTING[lighting])
            try:
                current, _ = renderer.render(T_w_cs)
            finally:
                renderer.set_lighting()
            est.set_desired(desired)
            d2, d3 = est._desired
            flow, inv_depth, confidence = est._match(est._input(current, "current"), d2, d3)
            pose = est._solve([flow, inv_depth, confidence])[0]
            out.append({"scene": scene, "view": view, "desired": desired, "current": current,
                        "flow": flow[0], "confidence": confidence[0, 0], "pose": pose})
        del renderer, info
    return out


def figure(pairs, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(len(pairs), 5, figsize=(15, 2.6 * len(pairs)), squeeze=False)
    for ax, p in zip(axes, pairs):
        size = np.hypot(*p["flow"])
        t_mm = 1000 * float(np.linalg.norm(p["pose"][:3]))
        ax[0].imshow(p["desired"]); ax[0].set_title(f"{p['scene']} view {p['view']}: desired")
        ax[1].imshow(p["current"]); ax[1].set_title("current: same pose, other light")
        ax[2].imshow(np.abs(p["current"].astype(int) - p["desired"].astype(int)).mean(-1), cmap="magma")
        ax[2].set_title("|difference|")
        plt.colorbar(ax[3].imshow(size, cmap="viridis"), ax=ax[3]); ax[3].set_title(f"|flow| (cells), max {size.max():.2f}")
        plt.colorbar(ax[4].imshow(p["confidence"], cmap="gray"), ax=ax[4]); ax[4].set_title(f"confidence; |t̂| = {t_mm:.1f} mm")
        for a in ax:
            a.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", default="shipped", help="checkpoint path or 'shipped' (default)")
    ap.add_argument("--scenes", nargs="+", default=["kitchen", "tabletop", "house", "objects"])
    ap.add_argument("--views", type=int, default=3, help="desired views per scene (default 3)")
    ap.add_argument("--lighting", default="moved", help="the current view's light: dim | bright | moved | tinted")
    ap.add_argument("--seed", type=int, default=1, help="the diagnostic's seed (default 1, as diagnose.py)")
    ap.add_argument("--out", type=Path, default=Path("outputs/goal_flow.png"))
    args = ap.parse_args(argv)
    import numpy as np

    from vs_lightning.errors import VSLightningError

    try:
        pairs = goal_pairs(args.ckpt, args.scenes, args.views, args.lighting, args.seed, 160, 120)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for p in pairs:
        size = np.hypot(*p["flow"])
        print(f"{p['scene']:>9} view {p['view']}: |t̂| {1000 * np.linalg.norm(p['pose'][:3]):5.1f} mm, "
              f"flow mean {size.mean():.3f} max {size.max():.2f} cells")
    print(f"figure: {figure(pairs, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
