"""Depth from the loop's own baseline, on the contraction diagnostic's views: which way of measuring it?

The refinement's translation is only as right as the inverse depth it is given (its scale, view by
view: ``benchmarks/depth_limit.py``). The servo loop knows what a single image pair does not: its
own metric motion between frames (``vs_lightning.servo.keyframe_depth``). On the diagnostic's
translated views (its seed space, never the benchmark's episodes) frame A is the current view and
frame B a view ``--baseline-mm`` away — further from the goal on the same line (``--direction
path``: where the loop was a few iterations before) or in a random direction (``random``: the
diagnostic's keyframe mode, ``diagnose.py keyframe_mm=``, which knows nothing of the goal's). The
loop's refinement of A against the desired image then runs with these inverse depths:

- ``network``: the network's own (the servo loop without keyframes);
- ``triangulated``: the network's flow A → B (its matcher, B in the desired image's place) with
  the known motion, per 1/4-grid cell (``flow = ρ·a + b``; clipped to 0.02–5 m⁻¹);
- ``flow``: the loop's ``controller.keyframe_depth.method=flow`` (that triangulation as a ratio to
  the network's, per cell, before the network's solve and the refinement);
- ``photometric``: the loop's ``method=photometric`` (the network's depth scaled per image block
  by the photometric cost of warping A into B), ``photometric_scale`` one scale for the image;
- ``rendered``: the render's (an oracle).

It prints the translation error ratio ``|t̂ − t| / |t|`` (median / p90) per way, beside each
depth's scale error per view (median ``|log ρ̂/ρ|``). docs/model.md, rounds 15–16.

    python benchmarks/baseline_depth.py --ckpt shipped --size-mm 5 10 20 50 --baseline-mm 30 --direction random
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # depth_limit's diagnostic views

WAYS = ("network", "triangulated", "flow", "photometric", "photometric_scale", "rendered")


def baseline_rows(ckpt: str, scenes, views: int, sizes_mm, baseline_mm: float, seed: int = 1,
                  progress: bool = True, direction: str = "path") -> list[dict]:
    """One dict per (scene, view, size): each way's translation ratio and each depth's scale."""
    import cv2
    import numpy as np
    from depth_limit import diagnostic_views

    from vs_lightning.errors import VSLightningError
    from vs_lightning.geometry import make_transform, matrix_to_axis_angle, relative_pose
    from vs_lightning.models.direct import DirectRefiner, average_rows
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, rigid_xi_numpy
    from vs_lightning.models.release import resolve_checkpoint
    from vs_lightning.servo.keyframe_depth import Keyframe, KeyframeDepth, apply_ratio, triangulated_inverse_depth

    est = OnnxPoseEstimator.from_checkpoint(resolve_checkpoint(ckpt, announce=False)[0])
    if not est.split:
        raise VSLightningError(f"{ckpt}: not a rigid-flow network (no flow and inverse depth to triangulate with)")
    refiner = est.direct = DirectRefiner(iterations=5)
    solver = dict(est.meta["solver"])
    symmetric = solver.pop("symmetric")
    focal = float(solver["focal"])
    loop = {m: KeyframeDepth(enabled=True, method=m, baseline_mm=baseline_mm) for m in ("flow", "photometric")}

    def xi_of(T):
        return np.concatenate([T[:3, 3], matrix_to_axis_angle(T[None, :3, :3])[0]])

    def solved(maps):  # the network's rigid solve on (possibly rescaled) maps: the refinement's start
        return average_rows(rigid_xi_numpy(*maps, **solver), symmetric)

    rows: list[dict] = []
    cam = SimpleNamespace(width=160, height=120, fovy_deg=60.0)
    for scene, view, renderer, T_w_cs, displacements, desired in diagnostic_views(scenes, views, seed, cam,
                                                                                   "baseline-depth views", progress):
        for kind, size, D in displacements:
            if kind != "translation" or float(size) not in sizes_mm:
                continue
            T_w_a = T_w_cs @ D
            truth = xi_of(relative_pose(T_w_a, T_w_cs))
            if direction == "path":  # the loop's earlier frame, further out on the same line
                u = -truth[:3] / np.linalg.norm(truth[:3])
            else:  # a direction that knows nothing of the goal's
                u = np.random.default_rng([seed, view, int(size), len(rows)]).normal(size=3)
                u /= np.linalg.norm(u)
            T_w_b = T_w_a @ make_transform(np.eye(3), u * baseline_mm / 1000.0)
            rgb_a, depth_a = renderer.render(T_w_a)
            rgb_b, _ = renderer.render(T_w_b)
            x_a, x_b = est._input(rgb_a, "current"), est._input(rgb_b, "frame B")
            T_a_b = relative_pose(T_w_a, T_w_b)
            est.set_desired(rgb_b)
            rho_tri, _ = triangulated_inverse_depth(est._match(x_a, *est._desired)[0][0], xi_of(T_a_b),
                                                    solver["grid_uv"], focal, solver["cell"])
            est.set_desired(desired)
            maps = est._match(x_a, *est._desired)
            own = solved(maps)
            rho_net, conf = maps[1][0, 0], maps[2][0, 0]
            a, d = refiner.prepare(x_a[0]), refiner.prepare(est._desired_input[0])
            H, W = a.grey.shape
            z = cv2.resize(depth_a, (W, H), interpolation=cv2.INTER_NEAREST)
            hit = z > 0
            rho_render = np.where(hit, 1.0 / np.maximum(z, 1e-6), 0.0).astype(np.float32)
            zq = cv2.resize(depth_a, rho_net.shape[::-1], interpolation=cv2.INTER_AREA)
            rho_q = np.where(zq > 0, 1.0 / np.maximum(zq, 1e-6), np.nan)
            rescaled = {"network": maps}
            for method, kd in loop.items():  # the servo loop's own code, frame B as its keyframe
                kd.reset()
                got = kd.ratio(maps, x_a, est, Keyframe(kd.image_of(x_b, est), T_a_b), a)
                rescaled[method] = maps if got is None else apply_ratio(maps, *got)
                if method == "photometric":
                    rescaled["photometric_scale"] = maps if got is None else apply_ratio(
                        maps, np.full_like(got[0], got[1]), got[1])
            est_xi = {w_: refiner.refine(a, d, m_[1][0, 0], conf, solved(m_), focal) for w_, m_ in rescaled.items()}
            est_xi["triangulated"] = refiner.refine(a, d, np.clip(rho_tri, 0.02, 5.0), conf, own, focal)
            est_xi["rendered"] = refiner.refine(a, d, rho_render, hit.astype(np.float32), own, focal)
            t = truth[:3]
            rows.append({"scene": scene, "view": view, "size_mm": float(size), "baseline_mm": float(baseline_mm),
                         **{k: float(np.linalg.norm(est_xi[k][:3] - t) / np.linalg.norm(t)) for k in WAYS},
                         **{f"{k}_depth_scale": float(np.nanmedian(r_ / rho_q)) for k, r_ in
                            (("network", rho_net), ("triangulated", rho_tri),
                             ("photometric", rescaled["photometric"][1][0, 0]))}})
    return rows


def table(rows: list[dict]) -> str:
    """Markdown: per size, each way's ratio median / p90 and each depth's |log scale| median."""
    import numpy as np

    lines = ["| size | pairs | " + " | ".join(f"{w} depth (median / p90)" for w in WAYS)
             + " | scale error, network / triangulated / photometric (median \\|log ρ̂/ρ\\|) |", "|---|---|" + "---|" * (len(WAYS) + 1)]
    for size in sorted({r["size_mm"] for r in rows}):
        sel = [r for r in rows if r["size_mm"] == size]
        cells = [f"{np.median([r[w] for r in sel]):.2f} / {np.percentile([r[w] for r in sel], 90):.2f}" for w in WAYS]
        scale = [f"{np.nanmedian([abs(np.log(r[k])) for r in sel if r[k] > 0]):.2f}"
                 for k in ("network_depth_scale", "triangulated_depth_scale", "photometric_depth_scale")]
        lines.append(f"| {size:g} mm | {len(sel)} | " + " | ".join(cells) + f" | {' / '.join(scale)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", default="shipped", help="a rigid-flow checkpoint, or 'shipped' (default)")
    ap.add_argument("--scenes", nargs="+", default=["house", "kitchen", "outdoor", "office", "objects", "tabletop"])
    ap.add_argument("--views", type=int, default=6, help="desired views per scene (default: %(default)s)")
    ap.add_argument("--size-mm", type=float, nargs="+", default=[5.0, 20.0, 50.0],
                    help="the diagnostic's translation sizes to measure (of 5, 10, 20, 50, 100, 200)")
    ap.add_argument("--baseline-mm", type=float, default=20.0, help="frame B's distance behind A (default: %(default)s)")
    ap.add_argument("--direction", choices=("path", "random"), default="path",
                    help="frame B: further out on the line to the goal (path, the loop's) or in a random direction")
    ap.add_argument("--seed", type=int, default=1, help="the diagnostic's seed (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "baseline_depth" / "baseline_depth.json")
    args = ap.parse_args(argv)
    from vs_lightning.errors import VSLightningError

    try:
        from vs_lightning.servo.contraction import TRANSLATION_SIZES_MM, check_settings

        check_settings(args.scenes, args.views, args.seed, 160, 120)
        bad = [s for s in args.size_mm if s not in TRANSLATION_SIZES_MM]
        if bad:
            raise VSLightningError(f"--size-mm {bad[0]:g}: expected sizes of the diagnostic "
                                   f"({', '.join(f'{s:g}' for s in TRANSLATION_SIZES_MM)})")
        if not args.baseline_mm > 0:
            raise VSLightningError(f"--baseline-mm {args.baseline_mm:g}: expected a distance > 0")
        rows = baseline_rows(args.ckpt, args.scenes, args.views, [float(s) for s in args.size_mm], args.baseline_mm,
                             args.seed, direction=args.direction)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table(rows))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows, "args": {k: str(v) for k, v in vars(args).items()}}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
