"""Where a training step of a preset goes on this machine, and which thread / worker split is fastest.

Composes ``train.py``'s config (default ``experiment=cpu``) on a real dataset, then for each
setting (torch threads × loader workers) runs ``--steps`` optimisation steps of the real model on
real batches (after ``--warmup``), timing per step: waiting for the loader's next batch (decode,
jitter, collation in the workers; 0 workers: in this process), the forward pass with the loss,
the backward pass and the optimiser step. Settings run one after the other in fresh child
processes (torch's thread pool is fixed per process), so they are measured side by side.

    python benchmarks/bench_train_step.py --data data/synthetic
    python benchmarks/bench_train_step.py --data data/synthetic --settings 1x1 2x1 --steps 20 --out outputs/bench/train_step.json

A "TxW" setting is T torch threads and W loader workers; suffixes try one more thing each:
``+cl`` channels-last weights and images, ``+bf16`` bfloat16 autocast of the forward pass (no
native bf16 on AVX2-only CPUs: expect it slower there), ``+compile`` ``torch.compile`` of the
network (inductor; its compile time is excluded: warm-up steps run first), e.g. ``2x1+cl``.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parse_setting(setting: str) -> tuple[int, int, set[str]]:
    """``"2x1+cl+bf16"`` → ``(2, 1, {"cl", "bf16"})``; a clear ``ValueError`` otherwise."""
    base, *extras = setting.split("+")
    try:
        t, w = (int(x) for x in base.split("x"))
    except ValueError:
        raise ValueError(f"setting {setting!r}: expected THREADSxWORKERS[+cl][+bf16][+compile], e.g. 2x1+cl") from None
    unknown = set(extras) - {"cl", "bf16", "compile"}
    if t < 1 or w < 0 or unknown:
        raise ValueError(f"setting {setting!r}: expected THREADSxWORKERS[+cl][+bf16][+compile], e.g. 2x1+cl")
    return t, w, set(extras)


def measure(data: str, experiment: str, threads: int, workers: int, steps: int, warmup: int,
            overrides: list[str], extras: frozenset[str] = frozenset()) -> dict:
    """One setting, in this process: median and mean ms per phase, s/step and the loader share."""
    import numpy as np
    import torch
    from hydra import compose, initialize_config_dir

    from vs_lightning.models.training import build_model
    from vs_lightning.models.utils import instantiate_plain

    torch.set_num_threads(threads)
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train", overrides=[f"experiment={experiment}", f"data.root={data}",
                                          f"data.num_workers={workers}", *overrides])
    from hydra.utils import instantiate

    dm = instantiate(cfg.data)
    dm.setup("fit")
    model = build_model(cfg).train()
    if "cl" in extras:
        for p in model.parameters():  # Module.to(memory_format=) refuses the non-4-D ones
            if p.dim() == 4:
                p.data = p.data.contiguous(memory_format=torch.channels_last)
    if "compile" in extras:
        model.net = torch.compile(model.net)
    opt = instantiate_plain(model.hparams.optimizer, model.parameters())  # the preset's optimiser
    it = iter(dm.train_dataloader())
    phases = {"loader": [], "forward": [], "backward": [], "optimizer": []}
    for k in range(warmup + steps):
        t0 = time.perf_counter()
        batch = next(it)
        batch = dm.on_after_batch_transfer(batch, 0)  # jitter_on=batch jitters here, as in fit
        if "cl" in extras:
            batch = {k: v.contiguous(memory_format=torch.channels_last) if torch.is_tensor(v) and v.dim() == 4 else v
                     for k, v in batch.items()} if isinstance(batch, dict) else batch
        t1 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled="bf16" in extras):
            _, out = model.forward_loss(batch)
        t2 = time.perf_counter()
        out["loss"].backward()
        t3 = time.perf_counter()
        opt.step()
        t4 = time.perf_counter()
        if k >= warmup:
            for name, dt in zip(phases, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                phases[name].append(1000 * dt)
    step_ms = [sum(v) for v in zip(*phases.values())]
    return {"setting": f"{threads}x{workers}" + "".join(f"+{e}" for e in sorted(extras)),
            "threads": threads, "workers": workers, "steps": steps, "batch": int(cfg.data.batch_size),
            "image_size": list(cfg.data.image_size),
            "ms_median": {k: round(float(np.median(v)), 1) for k, v in phases.items()},
            "s_per_step": round(float(np.mean(step_ms)) / 1000, 3),
            "loader_share": round(float(np.sum(phases["loader"]) / np.sum(step_ms)), 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(ROOT / "data" / "synthetic"))
    ap.add_argument("--experiment", default="cpu")
    ap.add_argument("--settings", nargs="+", default=["1x1", "2x1", "2x0", "1x2"],
                    help="THREADSxWORKERS, e.g. 1x1 (the cpu preset) 2x1")
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("overrides", nargs="*", help="more train.py overrides")
    args = ap.parse_args(argv)
    if not Path(args.data).is_dir():
        print(f"error: --data {args.data}: no such dataset folder (render one: python -m vs_lightning.data.render)",
              file=sys.stderr)
        return 2
    if args.child:
        t, w, extras = parse_setting(args.child)
        print(json.dumps(measure(args.data, args.experiment, t, w, args.steps, args.warmup, args.overrides,
                                 frozenset(extras))))
        return 0
    for setting in args.settings:
        try:
            parse_setting(setting)
        except ValueError as exc:
            print(f"error: --settings: {exc}", file=sys.stderr)
            return 2
    rows = []
    for setting in args.settings:
        cmd = [sys.executable, __file__, "--data", args.data, "--experiment", args.experiment, "--child", setting,
               "--steps", str(args.steps), "--warmup", str(args.warmup), *args.overrides]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"error: setting {setting} failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
            return 1
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        ms = r["ms_median"]
        print(f"{r['setting']:>12} (threads {r['threads']} × workers {r['workers']}): {r['s_per_step']:.3f} s/step  (median ms: loader "
              f"{ms['loader']:.0f}, forward {ms['forward']:.0f}, backward {ms['backward']:.0f}, optimizer "
              f"{ms['optimizer']:.0f}; loader share {100 * r['loader_share']:.0f} %)", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                                              "experiment": args.experiment, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
