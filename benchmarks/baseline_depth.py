"""Depth from the loop's own baseline: would a metric inverse depth of *this* scene fix the tails?

The refinement's translation is only as right as the inverse depth it is given (its scale, view by
view: ``benchmarks/depth_limit.py``). The servo loop knows something a single image pair does not:
its own metric motion between frames. This measures, on the contraction diagnostic's translated
views (its seed space, never the benchmark's episodes), what a depth triangulated from two of the
loop's frames would buy: frame A is the diagnostic's current view, frame B the view ``--baseline-mm``
further from the goal along the same line (where the loop was a few iterations before). The
network's flow A → B (its matcher, B in the desired image's place) with the known motion ``T_a_b``
gives, per 1/4-grid cell, the inverse depth that explains it (``flow = ρ·a + b``: ``a`` the
translation's, ``b`` the rotation's part of the cell's interaction matrix; least squares in ρ).
Then the loop's refinement of A against the desired image runs three ways, from the network's
estimate, with:

- ``network``: the network's own inverse depth (what the servo loop uses);
- ``baseline``: the triangulated one (clipped to 0.02–5 m⁻¹), the network's confidence;
- ``rendered``: the render's (an oracle).

and prints the translation error ratio ``|t̂ − t| / |t|`` (median / p90) beside each depth's scale
error ``median(ρ̂ / ρ)`` per view (|log| median). A measurement for choosing a design, not a
controller: nothing in the servo loop triangulates yet (docs/model.md, round 15).

    python benchmarks/baseline_depth.py --ckpt shipped --size-mm 5 20 50 --baseline-mm 20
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

WAYS = ("network", "baseline", "rendered")


def triangulated_inverse_depth(flow, xi_ab, grid_uv, focal: float, cell) -> "np.ndarray":
    """``(h, w)`` inverse depth (1/m) of image A's map cells from the flow A → B ``(2, h, w)`` (map
    cells, the matcher's) and the known ``ξ_ab = (t, θu)`` of ``T_a_b`` (B's camera in A's):
    per cell the least-squares ρ of ``flow = ρ·a + b`` (the point interaction matrix's translation
    and rotation parts, normalised units)."""
    import numpy as np

    x, y = (np.asarray(grid_uv, np.float64) / focal).reshape(2, -1)
    obs = np.asarray(flow, np.float64).reshape(2, -1).T * (np.array([cell[1], cell[0]], np.float64) / focal)
    v, w = np.asarray(xi_ab[:3], np.float64), np.asarray(xi_ab[3:], np.float64)
    a = np.stack([-v[0] + x * v[2], -v[1] + y * v[2]], axis=1)
    b = np.stack([x * y * w[0] - (1 + x * x) * w[1] + y * w[2], (1 + y * y) * w[0] - x * y * w[1] - x * w[2]], axis=1)
    rho = np.sum(a * (obs - b), axis=1) / np.maximum(np.sum(a * a, axis=1), 1e-12)
    return rho.reshape(flow.shape[1:]).astype(np.float32)


def baseline_rows(ckpt: str, scenes, views: int, sizes_mm, baseline_mm: float, seed: int = 1,
                  progress: bool = True) -> list[dict]:
    """One dict per (scene, view, size): each way's translation ratio and each depth's scale."""
    import cv2
    import numpy as np
    from depth_limit import diagnostic_views

    from vs_lightning.errors import VSLightningError
    from vs_lightning.geometry import matrix_to_axis_angle, relative_pose, se3_exp
    from vs_lightning.models.direct import DirectRefiner, average_rows
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, rigid_xi_numpy
    from vs_lightning.models.release import resolve_checkpoint

    est = OnnxPoseEstimator.from_checkpoint(resolve_checkpoint(ckpt, announce=False)[0])
    if not est.split:
        raise VSLightningError(f"{ckpt}: not a rigid-flow network (no flow and inverse depth to triangulate with)")
    refiner = DirectRefiner(iterations=5)
    solver = dict(est.meta["solver"])
    symmetric = solver.pop("symmetric")
    focal = float(solver["focal"])

    def xi_of(T):
        return np.concatenate([T[:3, 3], matrix_to_axis_angle(T[None, :3, :3])[0]])

    rows: list[dict] = []
    cam = SimpleNamespace(width=160, height=120, fovy_deg=60.0)
    for scene, view, renderer, T_w_cs, displacements, desired in diagnostic_views(scenes, views, seed, cam,
                                                                                   "baseline-depth views", progress):
        for kind, size, D in displacements:
            if kind != "translation" or float(size) not in sizes_mm:
                continue
            T_w_a = T_w_cs @ D
            truth = xi_of(relative_pose(T_w_a, T_w_cs))
            back = np.zeros(6)
            back[:3] = -truth[:3] / np.linalg.norm(truth[:3]) * baseline_mm / 1000.0
            T_w_b = T_w_a @ se3_exp(back)  # the loop's earlier frame, further out on the same line
            rgb_a, depth_a = renderer.render(T_w_a)
            rgb_b, _ = renderer.render(T_w_b)
            x_a = est._input(rgb_a, "current")
            est.set_desired(rgb_b)
            flow_ab = est._match(x_a, *est._desired)[0][0]
            rho_tri = triangulated_inverse_depth(flow_ab, xi_of(relative_pose(T_w_a, T_w_b)), solver["grid_uv"],
                                                 focal, solver["cell"])
            est.set_desired(desired)
            maps = est._match(x_a, *est._desired)
            own = average_rows(rigid_xi_numpy(*maps, **solver), symmetric)
            rho_net, conf = maps[1][0, 0], maps[2][0, 0]
            a, d = refiner.prepare(x_a[0]), refiner.prepare(est._desired_input[0])
            H, W = a.grey.shape
            z = cv2.resize(depth_a, (W, H), interpolation=cv2.INTER_NEAREST)
            hit = z > 0
            rho_render = np.where(hit, 1.0 / np.maximum(z, 1e-6), 0.0).astype(np.float32)
            zq = cv2.resize(depth_a, rho_net.shape[::-1], interpolation=cv2.INTER_AREA)
            rho_q = np.where(zq > 0, 1.0 / np.maximum(zq, 1e-6), np.nan)
            est_xi = {"network": refiner.refine(a, d, rho_net, conf, own, focal),
                      "baseline": refiner.refine(a, d, np.clip(rho_tri, 0.02, 5.0), conf, own, focal),
                      "rendered": refiner.refine(a, d, rho_render, hit.astype(np.float32), own, focal)}
            t = truth[:3]
            rows.append({"scene": scene, "view": view, "size_mm": float(size), "baseline_mm": float(baseline_mm),
                         **{k: float(np.linalg.norm(v[:3] - t) / np.linalg.norm(t)) for k, v in est_xi.items()},
                         "network_scale": float(np.nanmedian(rho_net / rho_q)),
                         "baseline_scale": float(np.nanmedian(rho_tri / rho_q))})
    return rows


def table(rows: list[dict]) -> str:
    """Markdown: per size, each way's ratio median / p90 and each depth's |log scale| median."""
    import numpy as np

    lines = ["| size | pairs | " + " | ".join(f"{w} depth (median / p90)" for w in WAYS)
             + " | scale error, network / baseline (median \\|log ρ̂/ρ\\|) |", "|---|---|" + "---|" * (len(WAYS) + 1)]
    for size in sorted({r["size_mm"] for r in rows}):
        sel = [r for r in rows if r["size_mm"] == size]
        cells = [f"{np.median([r[w] for r in sel]):.2f} / {np.percentile([r[w] for r in sel], 90):.2f}" for w in WAYS]
        scale = [f"{np.nanmedian([abs(np.log(r[k])) for r in sel if r[k] > 0]):.2f}"
                 for k in ("network_scale", "baseline_scale")]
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
                             args.seed)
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
