"""Time one tracked servo step two ways: on the current image or on the desired image.

A tracked step (``controller.tracking``) refines the last estimate without the network. Round 13
refined the *current* image against the desired one with the last network run's maps of its
current image (a view the camera has since left), choosing its pixels anew at every step; round
14 refines on the *desired* image with that image's own maps, its pixels and interaction matrices
made once per network run (:func:`vs_lightning.models.direct.track`). On diagnostic views
(``diagnose.py``'s seed space, never the benchmark's episodes) the network runs at a view
``--size-mm`` from the goal, then the tracked step is timed at the view a quarter closer (the
loop's next view at gain 0.25), both ways interleaved, on one thread (the desired image's
reference made anew every fourth step, as the default ``network_every: 5`` does):

    python benchmarks/bench_tracking.py [--ckpt shipped] [--scenes house office outdoor] [--size-mm 5] [--reps 300]

Prints the median and p90 milliseconds of each way and how far each lands from the truth.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one thread, before numpy
    os.environ[_var] = "1"

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

SIZES_MM = (5, 10, 20, 50)


def time_tracked_steps(ckpt: str, scenes, size_mm: int, reps: int, seed: int = 1) -> dict:
    """``{"current": [ms...], "desired": [ms...], "error_mm": {way: [...]}}`` over the scenes' first view."""
    import cv2
    import numpy as np

    from vs_lightning.errors import VSLightningError
    from vs_lightning.geometry import relative_pose
    from vs_lightning.models.direct import DirectRefiner, TrackedMaps, track
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator
    from vs_lightning.models.release import resolve_checkpoint
    from vs_lightning.servo.contraction import _displacements, view_rng
    from vs_lightning.servo.episodes import sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    cv2.setNumThreads(1)
    est = OnnxPoseEstimator.from_checkpoint(resolve_checkpoint(ckpt, announce=False)[0], threads=1)
    if not est.split:
        raise VSLightningError(f"{ckpt}: not a rigid-flow network (no maps to track with)")
    est.direct = DirectRefiner(iterations=5)
    times = {"current": [], "desired": []}
    errors = {"current": [], "desired": []}
    for scene in scenes:
        renderer, info = build_scene(builtin_kind(scene), scene, SimpleNamespace(width=160, height=120, fovy_deg=60.0))
        rng = view_rng(seed, scene, 0)
        T_w_cs, _ = sample_desired(info, renderer, rng)
        D = next(d for kind, size, d in _displacements(info, rng, T_w_cs) if kind == "translation" and size == size_mm)
        desired, _ = renderer.render(T_w_cs)
        est.set_desired(desired)
        est.predict_pose(renderer.render(T_w_cs @ D)[0])  # the network run, at size_mm
        closer = D.copy()
        closer[:3, 3] *= 0.75  # the loop's next view at gain 0.25
        truth = relative_pose(T_w_cs @ closer, T_w_cs)[:3, 3]
        x = est._input(renderer.render(T_w_cs @ closer)[0], "current")
        des = est.direct.prepare(est._desired_input[0])
        m = est.last_maps
        reference = None  # the desired image's, made at a network run's first tracked step
        for i in range(reps):
            # without the desired image's maps track() takes round 13's way (the current image's)
            for way, maps in (("current", TrackedMaps(m.inv_depth, m.confidence, m.focal, m.xi.copy())),
                              ("desired", TrackedMaps(m.inv_depth, m.confidence, m.focal, m.xi.copy(),
                                                      m.desired_inv_depth, m.desired_confidence, reference))):
                t0 = time.perf_counter()
                xi = track(est.direct, maps, est.direct.prepare(x[0]), des)
                times[way].append(1e3 * (time.perf_counter() - t0))
                if way == "desired":  # kept for a network run's 4 tracked steps (network_every 5)
                    reference = maps.reference if (i + 1) % 4 else None
                if i == 0:
                    errors[way].append(1e3 * float(np.linalg.norm(xi[:3] - truth)))
        del renderer, info
    return {"times": times, "error_mm": errors}


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", default="shipped", help="a .ckpt of train.py, a released .pt, or 'shipped'")
    ap.add_argument("--scenes", nargs="+", default=["house", "office", "outdoor"], help="held-out scenes")
    ap.add_argument("--size-mm", type=int, default=5, choices=SIZES_MM, help="the network run's distance to the goal")
    ap.add_argument("--reps", type=int, default=300, help="timed steps per way and scene (default: %(default)s)")
    args = ap.parse_args(argv)
    from vs_lightning.errors import VSLightningError

    if args.reps < 1:
        print(f"error: --reps {args.reps}: expected a whole number >= 1", file=sys.stderr)
        return 2
    try:
        from vs_lightning.servo.contraction import check_settings

        check_settings(args.scenes, 1, 1, 160, 120)
        res = time_tracked_steps(args.ckpt, args.scenes, args.size_mm, args.reps)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"one tracked step, {args.size_mm} mm → {0.75 * args.size_mm:g} mm from the goal, "
          f"{len(args.scenes)} scene(s) × {args.reps}, 1 thread:")
    for way, label in (("current", "on the current image (round 13)"), ("desired", "on the desired image (round 14)")):
        t, e = np.array(res["times"][way]), np.array(res["error_mm"][way])
        print(f"  {label}: {np.median(t):.2f} ms median, {np.percentile(t, 90):.2f} ms p90; "
              f"error after it {np.median(e):.2f} mm median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
