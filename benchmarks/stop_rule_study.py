"""Which stop rule ends the CNN's servo runs where they are precise, without cutting others short?

Runs the CNN controller with its stop test switched off for ``--max-iterations`` iterations on
episodes in *training-family* scenes (:mod:`vs_lightning.servo.onpolicy`: the renderer's
generators at scene indices no dataset uses; never the benchmark's VSSD or table-top scenes),
records per iteration the measured ``‖t̂‖`` / rotation and the true errors, then replays stop rules
on the recorded runs: a rule stops at the first iteration where it holds, and the episode's
outcome is the true error there (the camera does not move after a stop, so this equals running
the rule in the loop). Compared: the shipped rule (``conf/controller/cnn.yaml``), thresholds on
the estimate with several patiences, and "never stop" (the floor of what the estimator allows).

    python benchmarks/stop_rule_study.py                       # the shipped model, 8 scenes × 4 episodes
    python benchmarks/stop_rule_study.py --ckpt outputs/train/checkpoints/best.ckpt --lighting mixed

Writes ``runs.npz`` (the traces), ``rules.csv`` / ``rules.md`` (one row per rule) and
``stop_rule_study.png`` (true error against the measured translation) into ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from vs_lightning.servo.runner import PRECISE_ROT_DEG, PRECISE_T_M, SUCCESS_FRACTION, SUCCESS_ROT_DEG  # noqa: E402


def stop_iteration(meas_t_mm: np.ndarray, meas_r_deg: np.ndarray, t_mm: float, r_deg: float, patience: int) -> int | None:
    """First iteration at which "measured ‖t̂‖ < t_mm and rotation < r_deg" has held ``patience``
    iterations in a row (the runner's StopTest), or None when it never does."""
    ok = (meas_t_mm < t_mm) & (meas_r_deg < r_deg)
    run = 0
    for k, v in enumerate(ok):
        run = run + 1 if v else 0
        if run >= patience:
            return k
    return None


def replay(runs: list[dict], rule: dict) -> dict:
    """Outcome of every recorded run under ``rule`` (``t_mm``, ``r_deg``, ``patience``; None:
    never stop): success / precise rates, median final true error, mean iterations, and how
    many runs the rule stopped while the never-stop run would have been precise later
    ("cut short")."""
    succ, prec, err, its, cut = [], [], [], [], 0
    for r in runs:
        n = len(r["t_err_mm"])
        k = None if rule["t_mm"] is None else stop_iteration(r["meas_t_mm"], r["meas_r_deg"], rule["t_mm"],
                                                            rule["r_deg"], rule["patience"])
        k = n - 1 if k is None else k
        e_t, e_r = r["t_err_mm"][k], r["r_err_deg"][k]
        s = e_t / 1000.0 < SUCCESS_FRACTION * r["desired_distance_m"] and e_r < SUCCESS_ROT_DEG and not r["failed"]
        p = s and e_t / 1000.0 < PRECISE_T_M and e_r < PRECISE_ROT_DEG
        later = (r["t_err_mm"][k:] / 1000.0 < PRECISE_T_M) & (r["r_err_deg"][k:] < PRECISE_ROT_DEG)
        cut += int(not p and bool(later[-10:].all()))  # the run ends precise if left to go on
        succ.append(s), prec.append(p), err.append(e_t), its.append(k + 1)
    return {"success": float(np.mean(succ)), "precise": float(np.mean(prec)), "median_t_mm": float(np.median(err)),
            "p90_t_mm": float(np.percentile(err, 90)), "mean_iterations": float(np.mean(its)), "cut_short": cut}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", default="shipped", help="checkpoint path or 'shipped' (default)")
    ap.add_argument("--scenes", type=int, default=8, help="training-family scenes (default 8)")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per scene (default 4)")
    ap.add_argument("--weak-scenes", type=int, default=0,
                    help="how many of the scenes are weakly textured ones (default 0: the indices as they "
                         "come; 2 of 8 keeps the textureless case in a small sample)")
    ap.add_argument("--blank-scenes", type=int, default=0,
                    help="blank rooms on top of --scenes (default 0): flat untextured walls and furniture "
                         "with one or two small textured patches, the textureless kitchen's kind of scene "
                         "drawn from the training family")
    ap.add_argument("--tier", default="medium")
    ap.add_argument("--lighting", default="same", help="as evaluate.py's episode.lighting")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-iterations", type=int, default=150)
    ap.add_argument("--gain", type=float, default=None, help="PBVS gain (default: the controller's)")
    ap.add_argument("--backend", default="onnx", help="the CNN controller's controller.backend: onnx (default), "
                    "onnx_int8 or torch")
    ap.add_argument("--photometric-iterations", type=int, default=None,
                    help="the CNN controller's controller.photometric.iterations (direct refinement; "
                    "default: the controller's)")
    ap.add_argument("--network-every", type=int, default=None,
                    help="the CNN controller's controller.tracking.network_every (near the goal the network "
                    "every N-th iteration, the refinement alone between; default: the controller's)")
    ap.add_argument("--tracking-within-mm", type=float, default=None,
                    help="the CNN controller's controller.tracking.within_mm (tracked steps only while the last "
                    "estimate is this close to the goal; default: the controller's)")
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.FIELD=VALUE",
                    help="any other setting of the controller's groups (photometric, tracking, "
                    "keyframe_depth), e.g. --set keyframe_depth.enabled=false; repeatable")
    ap.add_argument("--out", default=str(ROOT / "outputs" / "stop_rule_study"))
    args = ap.parse_args(argv)
    if not 0 <= args.weak_scenes <= args.scenes:
        ap.error(f"--weak-scenes {args.weak_scenes}: expected 0 … --scenes ({args.scenes})")
    if args.blank_scenes < 0:
        ap.error(f"--blank-scenes {args.blank_scenes}: expected >= 0")

    import yaml
    from tqdm import tqdm

    from vs_lightning.servo.cnn import CNNController, CNNSettings
    from vs_lightning.servo.onpolicy import rollouts

    defaults = CNNSettings()  # the controller's settings: the shipped rule below is its stop rule
    gain = float(args.gain if args.gain is not None else defaults.gain)
    groups: dict = {"photometric": {}, "tracking": {}, "keyframe_depth": {}}  # the rest: the defaults
    if args.photometric_iterations is not None:
        groups["photometric"]["iterations"] = args.photometric_iterations
    if args.network_every is not None:
        groups["tracking"]["network_every"] = args.network_every
    if args.tracking_within_mm is not None:
        groups["tracking"]["within_mm"] = args.tracking_within_mm
    for item in args.set:
        key, eq, value = item.partition("=")
        group, dot, field = key.partition(".")
        if not (eq and dot and field) or group not in groups:
            ap.error(f"--set {item}: expected GROUP.FIELD=VALUE with GROUP one of {', '.join(groups)}")
        groups[group][field] = yaml.safe_load(value)
    # stop test off: no size is strictly below 0
    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.episodes import episode_lighting

    try:
        episode_lighting(args.lighting, 0)  # checked before the network loads
        ctrl = CNNController(ckpt=args.ckpt, gain=gain, backend=args.backend, stop_translation_m=0.0,
                             stop_rotation_deg=0.0, stop_patience=1, **groups)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    runs = []
    t0 = time.perf_counter()
    bar = tqdm(total=(args.scenes + args.blank_scenes) * args.episodes, desc="rollouts", unit="episode")
    for run in rollouts(ctrl, args.scenes, args.episodes, args.tier, args.seed, args.max_iterations,
                        lighting=args.lighting, weak_scenes=args.weak_scenes, blank_scenes=args.blank_scenes):
        res = run.result
        runs.append({"scene_index": run.scene_index, "scene": run.scene_name, "kind": run.scene_kind,
                     "episode": res.index, "lighting": res.lighting,
                     "t_err_mm": res.traces["t_err_mm"], "r_err_deg": res.traces["r_err_deg"],
                     "meas_t_mm": run.measured_translation_mm, "meas_r_deg": run.measured_rotation_deg,
                     "desired_distance_m": res.desired_distance_m,
                     "failed": res.failure.startswith(("non-finite", "left", "controller error", "unexpected"))})
        bar.update()
    bar.close()
    seconds = time.perf_counter() - t0

    rules = [{"name": "never stop (floor)", "t_mm": None, "r_deg": None, "patience": 0},
             {"name": f"shipped: ‖t̂‖ < {1000 * defaults.stop_translation_m:g} mm, {defaults.stop_rotation_deg:g}°, "
                      f"×{defaults.stop_patience}", "t_mm": 1000 * defaults.stop_translation_m,
              "r_deg": defaults.stop_rotation_deg, "patience": defaults.stop_patience}]
    for t_mm in (1.0, 1.5, 2.0, 3.0, 4.0):
        for patience in (3, 5, 8):
            rules.append({"name": f"‖t̂‖ < {t_mm:g} mm, 0.3°, ×{patience}", "t_mm": t_mm, "r_deg": 0.3,
                          "patience": patience})
    rows = [{**{k: v for k, v in r.items()}, **replay(runs, r)} for r in rules]

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "runs.npz", runs=np.array(runs, dtype=object), allow_pickle=True)
    cols = ["name", "success", "precise", "median_t_mm", "p90_t_mm", "mean_iterations", "cut_short"]
    with open(out / "rules.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    head = (f"Stop rules replayed on {len(runs)} CNN runs ({args.scenes} training-family scenes"
            f"{f', {args.weak_scenes} of them weakly textured' if args.weak_scenes else ''}"
            f"{f', + {args.blank_scenes} blank rooms' if args.blank_scenes else ''} × {args.episodes}, "
            f"tier {args.tier}, lighting {args.lighting}, gain {gain:g}, {args.max_iterations} iterations, "
            f"ckpt {args.ckpt}; {seconds:.0f} s)")
    md = [head, "", "| rule | success | precise | median final t (mm) | p90 (mm) | iterations | cut short |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['name']} | {100 * r['success']:.0f} % | {100 * r['precise']:.0f} % | {r['median_t_mm']:.1f} | "
                  f"{r['p90_t_mm']:.1f} | {r['mean_iterations']:.0f} | {r['cut_short']} |")
    from vs_lightning.sim.training_scenes import is_weakly_textured

    def texture_of(r) -> str:
        if r["kind"] == "blank_room":
            return "blank room"
        return "weak" if is_weakly_textured(r["scene_index"], args.seed) else "textured"

    md += ["", f"Per scene, {rules[1]['name']}:", "",
           "| scene | texture | success | precise | median final t (mm) |", "|---|---|---|---|---|"]
    for name in sorted({r["scene"] for r in runs}):
        sub_runs = [r for r in runs if r["scene"] == name]
        sub = replay(sub_runs, rules[1])
        md.append(f"| {name} | {texture_of(sub_runs[0])} | {100 * sub['success']:.0f} % | "
                  f"{100 * sub['precise']:.0f} % | {sub['median_t_mm']:.1f} |")
    by_texture = {}
    for r in runs:
        by_texture.setdefault(texture_of(r), []).append(r)
    if len(by_texture) > 1:
        md += ["", f"Per kind of scene, {rules[1]['name']}:", "",
               "| texture | runs | success | precise | median final t (mm) |", "|---|---|---|---|---|"]
        for kind, sub_runs in sorted(by_texture.items()):
            sub = replay(sub_runs, rules[1])
            md.append(f"| {kind} | {len(sub_runs)} | {100 * sub['success']:.0f} % | {100 * sub['precise']:.0f} % | "
                      f"{sub['median_t_mm']:.1f} |")
    (out / "rules.md").write_text("\n".join(md) + "\n")
    (out / "meta.json").write_text(json.dumps(vars(args) | {"gain": gain, "seconds": seconds}, indent=2))
    _figure(runs, out / "stop_rule_study.png")
    print("\n".join(md))
    print(f"results in {out}")
    return 0


def _figure(runs: list[dict], path: Path) -> None:
    """Left: true vs measured translation over the last half of every run (log-log); right: the
    true error along each run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for r in runs:
        h = len(r["t_err_mm"]) // 2
        ax[0].scatter(np.maximum(r["meas_t_mm"][h:], 1e-2), np.maximum(r["t_err_mm"][h:], 1e-2), s=3, alpha=0.3)
        ax[1].semilogy(r["t_err_mm"], lw=0.8, alpha=0.7)
    lim = [1e-1, 1e2]
    ax[0].plot(lim, lim, "k--", lw=0.8, label="true = measured")
    ax[0].axhline(10, color="r", lw=0.8, label="precise (10 mm)")
    ax[0].set(xscale="log", yscale="log", xlim=lim, ylim=lim, xlabel="measured ‖t̂‖ (mm)", ylabel="true ‖t‖ (mm)",
              title="second half of each run")
    ax[0].legend(fontsize=8)
    ax[1].axhline(10, color="r", lw=0.8)
    ax[1].set(xlabel="iteration", ylabel="true translation error (mm)", title="CNN runs, stop test off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
