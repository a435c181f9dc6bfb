"""What limits the direct refinement: the network's inverse depth, or the optimisation?

On the contraction diagnostic's translated views (its own seed space: the same desired views and
displacements as ``python diagnose.py seed=…``, never the benchmark's episodes) this runs the
servo loop's refinement (``controller.photometric``, :class:`~vs_lightning.models.direct.DirectRefiner`)
four ways on each pair and prints, per translation size, the translation error ratio
``|t̂ − t| / |t|`` (median / p90):

- ``own``: the network's estimate (no refinement);
- ``refined``: the refinement as the servo loop runs it (the network's inverse depth);
- ``from truth``: the same refinement started at the true motion — if it ends where ``refined``
  does, the optimisation is not what limits it, the cost's minimum is;
- ``rendered depth``: the refinement started at the network's estimate with the *render's* inverse
  depth in place of the network's (an oracle: the ceiling of a better depth; never in the loop).

and the network's inverse-depth scale ``median(ρ̂ / ρ)`` over the view (1 = right; the
translation that explains an image motion scales with its inverse). ``--mixed`` adds each view's
mixed medium-tier displacement (the diagnostic's ``mixed`` row: ≈ 14 cm and 9° at the median),
where the start is several pixels off and the rendered-depth way also shows the refinement's reach,
with each way's rotation error.

    python benchmarks/depth_limit.py --ckpt shipped
    python benchmarks/depth_limit.py --ckpt shipped --mixed
    python benchmarks/depth_limit.py --ckpt outputs/r13/checkpoints/last.ckpt --views 6 --out outputs/depth_limit/r13.json

Needs a network with the split servo graphs (the rigid-flow models, e.g. the shipped one).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

WAYS = ("own", "refined", "from_truth", "rendered_depth")


def depth_limit_rows(ckpt: str, scenes, views: int, seed: int = 1, max_mm: float = 50.0, iterations: int = 5,
                     width: int = 160, height: int = 120, progress: bool = True, mixed: bool = False) -> list[dict]:
    """One dict per translated pair (and with ``mixed`` per mixed displacement): scene, view,
    ``kind`` (``translation`` / ``mixed``), size (mm), the translation ratio of each of
    :data:`WAYS`, its rotation error (``<way>_rot_deg``), and ``rho_scale`` (the network's inverse
    depth over the render's, median over the view)."""
    import cv2
    import numpy as np

    from vs_lightning.errors import VSLightningError
    from vs_lightning.geometry import matrix_to_axis_angle, relative_pose
    from vs_lightning.models.direct import DirectRefiner, average_rows
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, rigid_xi_numpy
    from vs_lightning.models.release import resolve_checkpoint

    est = OnnxPoseEstimator.from_checkpoint(resolve_checkpoint(ckpt, announce=False)[0])
    if not est.split:
        raise VSLightningError(f"{ckpt}: not a rigid-flow network (no inverse-depth map to refine with)")
    refiner = DirectRefiner(iterations=iterations)
    solver = dict(est.meta["solver"])
    symmetric = solver.pop("symmetric")
    focal = float(solver["focal"])
    cam = SimpleNamespace(width=width, height=height, fovy_deg=60.0)
    rows: list[dict] = []
    for scene, view, renderer, T_w_cs, displacements, desired in diagnostic_views(scenes, views, seed, cam,
                                                                                   "depth-limit views", progress):
        est.set_desired(desired)
        d2, d3 = est._desired
        des = refiner.prepare(est._desired_input[0])
        for kind, size, D in displacements:
            if not ((kind == "translation" and size <= max_mm) or (kind == "mixed" and mixed)):
                continue
            T_w_c = T_w_cs @ D
            current_rgb, depth = renderer.render(T_w_c)
            truth = relative_pose(T_w_c, T_w_cs)
            xi_true = np.concatenate([truth[:3, 3], matrix_to_axis_angle(truth[None, :3, :3])[0]])
            x = est._input(current_rgb, "current")
            maps = est._match(x, d2, d3)
            _, rho, conf = maps
            own = average_rows(rigid_xi_numpy(*maps, **solver), symmetric)
            cur = refiner.prepare(x[0])
            H, W = cur.grey.shape
            z = cv2.resize(depth, (W, H), interpolation=cv2.INTER_NEAREST)
            hit = z > 0
            rho_true = np.where(hit, 1.0 / np.maximum(z, 1e-6), 0.0).astype(np.float32)
            est_xi = {
                "own": own,
                "refined": refiner.refine(cur, des, rho[0, 0], conf[0, 0], own, focal),
                "from_truth": refiner.refine(cur, des, rho[0, 0], conf[0, 0], xi_true, focal),
                "rendered_depth": refiner.refine(cur, des, rho_true, hit.astype(np.float32), own, focal),
            }
            rho_up = cv2.resize(rho[0, 0], (W, H), interpolation=cv2.INTER_LINEAR)
            t = xi_true[:3]
            rows.append({"scene": scene, "view": view, "kind": kind, "size_mm": float(size),
                         **{k: float(np.linalg.norm(v[:3] - t) / np.linalg.norm(t)) for k, v in est_xi.items()},
                         **{f"{k}_rot_deg": float(np.degrees(np.linalg.norm(v[3:] - xi_true[3:])))
                            for k, v in est_xi.items()},
                         "rho_scale": float(np.median(rho_up[hit] / rho_true[hit])) if hit.any() else float("nan")})
    return rows


def diagnostic_views(scenes, views: int, seed: int, cam, desc: str, progress: bool = True):
    """The contraction diagnostic's desired views, as ``python diagnose.py seed=…`` draws them:
    per view ``(scene, view, renderer, T_w_cs, displacements, desired_rgb)``, the displacements in
    the diagnostic's order (``(kind, size, D)``, the current camera at ``T_w_cs @ D``); a progress
    bar over the views."""
    from tqdm import tqdm

    from vs_lightning.servo.contraction import _displacements, view_rng
    from vs_lightning.servo.episodes import sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    bar = tqdm(total=len(scenes) * views, desc=desc, unit="view", disable=not progress)
    for scene in scenes:
        renderer, info = build_scene(builtin_kind(scene), scene, cam)
        for view in range(views):
            rng = view_rng(seed, scene, view)
            T_w_cs, _ = sample_desired(info, renderer, rng)
            displacements = _displacements(info, rng, T_w_cs)
            desired, _ = renderer.render(T_w_cs)
            yield scene, view, renderer, T_w_cs, displacements, desired
            bar.update()
        del renderer, info
    bar.close()


def table(rows: list[dict]) -> str:
    """Markdown: per size, each way's ratio median / p90, and the depth scale's median / p10–p90."""
    import numpy as np

    def line(label: str, sel: list[dict]) -> str:
        cells = [f"{np.median([r[w] for r in sel]):.2f} / {np.percentile([r[w] for r in sel], 90):.2f}" for w in WAYS]
        s = [r["rho_scale"] for r in sel]
        return (f"| {label} | {len(sel)} | " + " | ".join(cells)
                + f" | {np.median(s):.2f} ({np.percentile(s, 10):.2f}–{np.percentile(s, 90):.2f}) |")

    lines = ["| size | pairs | " + " | ".join(f"{w} (median / p90)" for w in WAYS) + " | ρ̂/ρ median (p10–p90) |",
             "|---|---|" + "---|" * (len(WAYS) + 1)]
    translated = [r for r in rows if r.get("kind", "translation") == "translation"]
    for size in sorted({r["size_mm"] for r in translated}):
        lines.append(line(f"{size:g} mm", [r for r in translated if r["size_mm"] == size]))
    mixed = [r for r in rows if r.get("kind") == "mixed"]
    if mixed:
        lines.append(line("mixed (medium tier)", mixed))
        lines += ["", "Mixed displacement, rotation error (degrees, median / p90): " + "; ".join(
            f"{w} {np.median([r[f'{w}_rot_deg'] for r in mixed]):.2f} / "
            f"{np.percentile([r[f'{w}_rot_deg'] for r in mixed], 90):.2f}" for w in WAYS)]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", default="shipped", help="a .ckpt of train.py, a released .pt, or 'shipped'")
    ap.add_argument("--scenes", nargs="+", default=None, help="held-out scenes (default: every one, as diagnose.py)")
    ap.add_argument("--views", type=int, default=6, help="desired views per scene (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="the diagnostic's seed (default: %(default)s)")
    ap.add_argument("--max-mm", type=float, default=50.0, help="largest translation size kept (default: %(default)s)")
    ap.add_argument("--iterations", type=int, default=5, help="Gauss–Newton steps (default: %(default)s)")
    ap.add_argument("--mixed", action="store_true",
                    help="also each view's mixed medium-tier displacement (the diagnostic's mixed row)")
    ap.add_argument("--out", type=Path, default=None, help="also write the rows and the table as JSON here")
    args = ap.parse_args(argv)
    from vs_lightning.errors import VSLightningError

    try:
        from vs_lightning.servo.contraction import check_settings
        from vs_lightning.sim.vssd import held_out_scenes

        scenes = args.scenes or held_out_scenes()
        check_settings(scenes, args.views, args.seed, 160, 120)
        rows = depth_limit_rows(args.ckpt, scenes, args.views, args.seed, args.max_mm, args.iterations,
                                mixed=args.mixed)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not rows:
        print("error: no translated pairs (raise --max-mm to 5 or more)", file=sys.stderr)
        return 2
    text = table(rows)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"ckpt": args.ckpt, "rows": rows, "table": text}, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
