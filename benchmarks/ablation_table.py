"""Ablation table of training runs: contraction rows + validation errors + cost per step.

For each run directory (a `python train.py` output: checkpoints/best.ckpt, csv/metrics.csv)
it runs the estimator contraction diagnostic (`vs_lightning.servo.contraction`, the benchmark's
scenes and camera, its own seeds) and reads the last validation row; with `--both-directions`
it also measures the symmetric estimate (both image orders averaged: the flownetc_rigid
network's own `symmetric` switch, a wrapper for the others).

    python benchmarks/ablation_table.py --runs "today's preset=/tmp/probe/base600" \\
        "LS head=/tmp/probe/rigid600" --both-directions --out outputs/bench/ablation.md

Cost per step is measured separately (`--step-cost`: forward + backward + Adam of batch 32 at
128x96, 1 thread, model only) so that it does not depend on what else ran during training.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

T_SIZES = ("5mm", "20mm", "50mm", "200mm")
R_SIZES = ("0.25deg", "2deg", "10deg")


class _BothDirections:
    """Average an estimator's T(current, desired) with inv(T(desired, current))."""

    def __init__(self, est):
        self.est = est

    def predict_batch(self, currents, desireds):
        import numpy as np

        from vs_lightning.geometry import axis_angle_to_matrix, make_transform, matrix_to_axis_angle

        a = self.est.predict_batch(currents, desireds)
        b = np.linalg.inv(self.est.predict_batch(desireds, currents))
        w = 0.5 * (matrix_to_axis_angle(a[:, :3, :3]) + matrix_to_axis_angle(b[:, :3, :3]))
        return make_transform(axis_angle_to_matrix(w), 0.5 * (a[:, :3, 3] + b[:, :3, 3]))


def _last_val(run: Path) -> dict:
    f = run / "csv" / "metrics.csv"
    if not f.is_file():
        return {}
    rows = [r for r in csv.DictReader(f.open()) if r.get("val/trans_err_median_cm")]
    if not rows:
        return {}
    r = rows[-1]
    return {"step": int(r["step"]), "t_cm": float(r["val/trans_err_median_cm"]),
            "r_deg": float(r["val/rot_err_median_deg"]),
            "epe": float(r["val/flow_epe"]) if r.get("val/flow_epe") else None}


def _step_cost(ckpt: Path, steps: int = 3) -> float:
    import torch

    from vs_lightning.models.estimator import load_checkpoint
    from vs_lightning.models.utils import build_net

    torch.set_num_threads(1)
    hp = load_checkpoint(ckpt)["hyper_parameters"]
    net = build_net(hp["net"]).train()
    H, W = hp["image_size"]
    x = torch.randn(32, 3, H, W)
    opt = torch.optim.Adam(net.parameters())
    for i in range(steps + 1):
        if i == 1:
            t0 = time.perf_counter()
        pose, flows = net.forward_with_flow(x, x)
        (pose.square().sum() + sum(f.square().mean() for f in flows)).backward()
        opt.step()
        opt.zero_grad()
    return (time.perf_counter() - t0) / steps


def _row(name: str, res: dict, val: dict, cost: float | None) -> list[str]:
    t, r, m = res["translation"], res["rotation"], res["mixed"]
    f = lambda v, p=2: "—" if v is None else f"{v:.{p}f}"  # noqa: E731
    return ([name] + [f(t[k]["ratio_median"]) for k in T_SIZES] + [f(t["50mm"]["gain_median"]),
            f(t["100mm"]["spurious_rotation_deg_median"])] + [f(r[k]["ratio_median"]) for k in R_SIZES]
            + [f(r["1deg"]["spurious_translation_mm_median"], 1), f(m["translation_ratio_median"]),
               f(m["rotation_ratio_median"]), f(val.get("t_cm")), f(val.get("r_deg")), f(val.get("epe")),
               f(cost)])


HEADER = (["run"] + [f"t {k}" for k in T_SIZES] + ["gain 50mm", "spur. rot @100mm (°)"]
          + [f"r {k}" for k in R_SIZES] + ["spur. t @1° (mm)", "mixed t", "mixed r", "val t (cm)",
                                           "val r (°)", "val EPE (px)", "s/step"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, help="NAME=RUN_DIR")
    ap.add_argument("--both-directions", action="store_true")
    ap.add_argument("--step-cost", action="store_true")
    ap.add_argument("--views-per-scene", type=int, default=6)
    ap.add_argument("--out", default=None, help="markdown file (and a .json beside it)")
    args = ap.parse_args(argv)

    import torch

    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.servo.contraction import contraction_diagnostic

    torch.set_num_threads(1)
    rows, raw = [], {}
    for spec in args.runs:
        name, _, d = spec.partition("=")
        run = Path(d)
        ckpt = run / "checkpoints" / "best.ckpt"
        if not ckpt.is_file():
            print(f"error: {ckpt} not found", file=sys.stderr)
            return 2
        val = _last_val(run)
        cost = _step_cost(ckpt) if args.step_cost else None
        est = PoseEstimator.from_checkpoint(ckpt)
        own_switch = hasattr(est.net, "symmetric")
        variants = [("", False)] + ([(" + both directions", True)] if args.both_directions else [])
        for suffix, both in variants:
            if own_switch:
                est.net.symmetric = both
                e = est
            else:
                e = _BothDirections(est) if both else est
            res = contraction_diagnostic(e, views_per_scene=args.views_per_scene, progress=False)
            rows.append(_row(name + suffix, res, val, cost))
            raw[name + suffix] = {"run": str(run), "val": val, "s_per_step": cost,
                                  "translation": res["translation"], "rotation": res["rotation"],
                                  "mixed": res["mixed"]}
            print(" | ".join(rows[-1]), flush=True)
    md = "\n".join(["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
                   + ["| " + " | ".join(r) + " |" for r in rows])
    print(md)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(md + "\n")
        out.with_suffix(".json").write_text(json.dumps(raw, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
