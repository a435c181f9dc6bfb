"""What the CNN controller measured at every iteration of one benchmark episode, beside the truth.

Replays one episode of ``evaluate.py`` (the same scene, tier, seed, episode index and lighting:
the same poses as the benchmark's) with the CNN controller and prints, per iteration, whether the
network ran or the step was tracked, the true and the estimated translation to the goal (mm, in
the current camera's frame), the cosine between them, and the true and estimated rotation (θu,
degrees). For understanding a failure, not for choosing a design: choices are made on the
diagnostic and the training-family probes (docs/model.md).

``--training-scene INDEX`` replays an episode of the training-family probes instead
(``benchmarks/stop_rule_study.py``, ``selection_probes.py``: the same scene, seed and poses;
``--blank``: the blank room of that index; the probes' scenes are ``train_scene_<INDEX>``, their
``runs.npz`` lists each run's scene and episode) — where a design may be chosen.

    python benchmarks/episode_trace.py --scene office --index 2 --lighting moved
    python benchmarks/episode_trace.py --scene office --index 2 --every 4 --csv outputs/trace/office_2.csv
    python benchmarks/episode_trace.py --training-scene 100009 --index 2 --lighting moved --max-iterations 150

``--lighting``: the current views' light (``same``, ``bright``, ``dim``, ``moved``, ``tinted``; the
benchmark's ``episode.lighting=mixed`` gives episode i the i-th of bright … tinted in turn, so its
episode 2 is ``--index 2 --lighting moved``).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

FIELDS = ("iteration", "network", "true_t_mm", "est_t_mm", "cos", "true_tx_mm", "true_ty_mm", "true_tz_mm",
          "est_tx_mm", "est_ty_mm", "est_tz_mm", "true_r_deg", "est_r_deg", "true_rx_deg", "true_ry_deg",
          "true_rz_deg", "est_rx_deg", "est_ry_deg", "est_rz_deg")


def trace_episode(scene: str | int, index: int, tier: str = "medium", seed: int = 0, lighting: str = "same",
                  ckpt: str = "shipped", max_iterations: int = 200, controller_settings: dict | None = None,
                  blank: bool = False):
    """``(rows, result)``: one dict of :data:`FIELDS` per iteration, and the episode's result.
    ``scene``: a held-out scene's name, or a training-family scene's index (an int: the probes'
    scene, ``blank``: its blank room)."""
    import numpy as np

    from vs_lightning.errors import VSLightningError
    from vs_lightning.geometry import matrix_to_axis_angle, relative_pose
    from vs_lightning.servo.controllers import CNNController
    from vs_lightning.servo.episodes import LIGHTING, make_episodes
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import run_episode
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    if lighting not in LIGHTING:  # one light for the whole episode ("mixed" is the benchmark's cycle)
        raise VSLightningError(f"--lighting {lighting}: expected same or one of "
                               f"{', '.join(k for k in LIGHTING if k != 'same')}")
    if index < 0:
        raise VSLightningError(f"--index {index}: expected a whole number >= 0")
    if isinstance(scene, int):  # as the probes' rollouts build it (their 160×120 camera)
        from vs_lightning.camera import PinholeCamera
        from vs_lightning.servo.onpolicy import training_family_scene

        renderer, info = training_family_scene(PinholeCamera.from_fov(160, 120, 60.0, 0.02, 80.0), scene, seed,
                                               blank)
    else:
        renderer, info = build_scene(builtin_kind(scene), scene, SimpleNamespace(width=160, height=120,
                                                                                 fovy_deg=60.0))
    robot = make_robot("free_flyer")
    episode = make_episodes(info, renderer, tier, index + 1, seed, robot, lighting)[index]  # poses as the benchmark's
    controller = CNNController(ckpt=ckpt, **(controller_settings or {}))
    feature, pose = controller.feature, {"T": episode.T_w_c0.copy()}
    step, measure = robot.step, feature.measure

    def stepped(T, twist):  # the camera's pose as the runner moves it (the truth for the next measure)
        pose["T"] = step(T, twist)
        return pose["T"]

    rows: list[dict] = []

    def measured(current):
        m = measure(current)
        truth = relative_pose(pose["T"], episode.T_w_cs)
        t, e = 1e3 * truth[:3, 3], 1e3 * np.asarray(m.error[:3])
        r, er = np.degrees(matrix_to_axis_angle(truth[None, :3, :3])[0]), np.degrees(np.asarray(m.error[3:6]))
        cos = float(t @ e / (np.linalg.norm(t) * np.linalg.norm(e))) if np.linalg.norm(e) > 0 else float("nan")
        rows.append(dict(zip(FIELDS, (len(rows), not m.info.get("tracked", False), float(np.linalg.norm(t)),
                                      float(np.linalg.norm(e)), cos, *t, *e, float(np.linalg.norm(r)),
                                      float(np.linalg.norm(er)), *r, *er))))
        return m

    robot.step, feature.measure = stepped, measured
    result = run_episode(renderer, info, episode, controller, robot, max_iterations=max_iterations,
                         record_images=False)
    return rows, result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--scene", help="a held-out scene (house, kitchen, outdoor, office, objects, tabletop)")
    where.add_argument("--training-scene", type=int, metavar="INDEX",
                       help="a training-family scene of the probes (e.g. 100009: train_scene_100009)")
    ap.add_argument("--blank", action="store_true", help="with --training-scene: the blank room of that index")
    ap.add_argument("--index", type=int, default=0, help="the episode's index in its scene (default: %(default)s)")
    ap.add_argument("--tier", default="medium", help="easy, medium or hard (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="the benchmark's seed (default: %(default)s)")
    ap.add_argument("--lighting", default="same", help="the current views' light (default: %(default)s)")
    ap.add_argument("--ckpt", default="shipped", help="a .ckpt of train.py, a released .pt, or 'shipped'")
    ap.add_argument("--max-iterations", type=int, default=200, help="(default: %(default)s)")
    ap.add_argument("--every", type=int, default=1, help="print every n-th iteration (default: %(default)s)")
    ap.add_argument("--csv", type=Path, default=None, help="also write every iteration's row here")
    args = ap.parse_args(argv)
    from vs_lightning.errors import VSLightningError

    try:
        from vs_lightning.servo.contraction import check_settings
        from vs_lightning.servo.episodes import check_tier

        if args.scene is not None:
            check_settings([args.scene], 1, args.seed, 160, 120)
        elif args.training_scene < 0:
            raise VSLightningError(f"--training-scene {args.training_scene}: expected a scene index >= 0")
        if args.blank and args.scene is not None:
            raise VSLightningError("--blank: only with --training-scene")
        check_tier(args.tier)
        if args.every < 1 or args.max_iterations < 1:
            raise VSLightningError("--every and --max-iterations: expected whole numbers >= 1")
        scene = args.scene if args.scene is not None else args.training_scene
        rows, result = trace_episode(scene, args.index, args.tier, args.seed, args.lighting, args.ckpt,
                                     args.max_iterations, blank=args.blank)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{result.scene} {args.tier} seed {args.seed} episode {args.index}, lighting {args.lighting}: "
          f"{'success' if result.success else 'failure'}"
          + (f" ({result.failure})" if result.failure else "")
          + f", final {result.final_translation_mm:.1f} mm / {result.final_rotation_deg:.2f}° after {result.iterations} iterations")
    print(" it | step    | true t mm | est t mm |   cos | true t (x, y, z) mm  | est t (x, y, z) mm   "
          "| true θu (x, y, z) °  | est θu (x, y, z) °")
    for r in rows[::args.every]:
        print(f"{r['iteration']:3d} | {'network' if r['network'] else 'tracked'} | {r['true_t_mm']:9.1f} | "
              f"{r['est_t_mm']:8.1f} | {r['cos']:+.2f} | "
              f"{r['true_tx_mm']:6.0f} {r['true_ty_mm']:6.0f} {r['true_tz_mm']:6.0f} | "
              f"{r['est_tx_mm']:6.0f} {r['est_ty_mm']:6.0f} {r['est_tz_mm']:6.0f} | "
              f"{r['true_rx_deg']:6.1f} {r['true_ry_deg']:6.1f} {r['true_rz_deg']:6.1f} | "
              f"{r['est_rx_deg']:6.1f} {r['est_ry_deg']:6.1f} {r['est_rz_deg']:6.1f}")
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with args.csv.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
