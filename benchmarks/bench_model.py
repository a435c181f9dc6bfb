"""Model speed: inference ms/pair, training pairs/s, start-up to first prediction.

    python benchmarks/bench_model.py [--threads 2] [--out outputs/bench/model.json] [--quick]

Measures, on the CPU with ``--threads`` torch threads (2 = the project's machines):

- inference (batch 1, eval, no grad) of FlowNetS at the paper's 512x384 / width 1 and
  of the CPU preset's model at its size (conf/train.yaml + experiment=cpu);
- training pairs/s of the CPU preset: forward + loss + backward + Adam step on batches
  of the preset's size (model only; data loading excluded);
- start-up to first prediction: a fresh ``python`` process that imports
  ``PoseEstimator`` (eager) or ``OnnxPoseEstimator`` (its graphs cached by a first run), loads a
  CPU-preset checkpoint and predicts one 640x480 pair;
- the servo step of the CNN controller (1 thread): eager PyTorch vs ONNX Runtime with the
  desired image encoded once, side by side (`--ckpt`, default the shipped model).

Targets (issues): <= 10 ms inference (CPU preset), >= 100 pairs/s training, start-up <= 2 s,
<= 8 ms servo step.
Prints a table and writes JSON. Timings are medians; on a shared machine run it twice.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))


def _preset():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("train", overrides=["paths.output_dir=/tmp/bench"])
    return (
        OmegaConf.to_container(cfg.model, resolve=True),
        OmegaConf.to_container(cfg.loss, resolve=True),
        OmegaConf.to_container(cfg.optim, resolve=True),
        list(cfg.data.image_size),
        int(cfg.data.batch_size),
    )


def _median_ms(fn, reps: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1000.0


def bench_inference(net_cfg: dict, image_size, reps: int) -> dict:
    import torch

    from vs_lightning.models.utils import build_net

    net = build_net(net_cfg).eval()
    h, w = image_size
    x = torch.randn(1, 3, h, w)
    with torch.no_grad():
        ms = _median_ms(lambda: net(x, x), reps)
    return {"model": f"{net_cfg['_target_'].rsplit('.', 1)[-1]}(width={net_cfg.get('width')})",
            "image_size": [h, w], "ms_per_pair": round(ms, 2),
            "params_M": round(sum(p.numel() for p in net.parameters()) / 1e6, 2)}


def bench_training(model_cfg, loss_cfg, optim_cfg, image_size, batch: int, reps: int) -> dict:
    import torch

    from vs_lightning.models.module import PoseRegressor
    from vs_lightning.models.utils import instantiate_plain

    m = PoseRegressor(net=model_cfg, loss=loss_cfg, optimizer=optim_cfg).train()
    opt = instantiate_plain(optim_cfg, m.parameters())
    h, w = image_size
    g = torch.Generator().manual_seed(0)
    b = {"current": torch.randn(batch, 3, h, w, generator=g), "desired": torch.randn(batch, 3, h, w, generator=g),
         "pose": torch.cat([torch.randn(batch, 3, generator=g) * 0.1, torch.tensor([[1.0, 0, 0, 0]]).repeat(batch, 1)], 1)}

    def step():
        opt.zero_grad(set_to_none=True)
        _, out = m.forward_loss(b)
        out["loss"].backward()
        opt.step()

    ms = _median_ms(step, reps)
    return {"batch": batch, "image_size": [h, w], "ms_per_step": round(ms, 1),
            "pairs_per_s": round(batch / (ms / 1000.0), 1)}


def bench_servo_step(ckpt: str, threads: int, reps: int) -> dict:
    """The CNN controller's estimate per servo iteration (preprocessing + network + pose to
    matrix) on 160x120 images, eager PyTorch vs ONNX Runtime with the desired image encoded once
    per episode, side by side on ``threads`` threads; and their largest pose difference."""
    import numpy as np

    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

    rng = np.random.default_rng(0)
    desired = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    currents = [np.roll(desired, k, axis=1) for k in range(1, 9)]
    eager = PoseEstimator.from_checkpoint(ckpt)
    onnx = OnnxPoseEstimator.from_checkpoint(ckpt, threads=threads)  # exports on first use (cached)
    onnx.set_desired(desired)
    it = iter(range(10**9))
    ms_eager = _median_ms(lambda: eager.predict(currents[next(it) % 8], desired), reps)
    ms_onnx = _median_ms(lambda: onnx.predict(currents[next(it) % 8], desired), reps)
    diff = max(float(np.abs(eager.predict_pose(c, desired) - onnx.predict_pose(c, desired)).max()) for c in currents)
    return {"image": "160x120 -> network input", "ms_eager": round(ms_eager, 2), "ms_onnx": round(ms_onnx, 2),
            "speedup": round(ms_eager / ms_onnx, 2), "max_pose_diff": diff, "model": type(eager.net).__name__}


# a fresh process: import the estimator, load the checkpoint, predict one 640x480 pair; prints the
# three times and whether torch was imported. {module}.{cls}: PoseEstimator (eager) or OnnxPoseEstimator
_CHILD = r"""
import time, sys
t0 = time.perf_counter()
import numpy as np
from vs_lightning.models.{module} import {cls}
t1 = time.perf_counter()
est = {cls}.from_checkpoint(sys.argv[1])
t2 = time.perf_counter()
rng = np.random.default_rng(0)
a = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
T = est.predict(a, a)
t3 = time.perf_counter()
print(f"{{t1 - t0:.4f}} {{t2 - t1:.4f}} {{t3 - t2:.4f}} {{int('torch' in sys.modules)}}")
"""
_CHILD_EAGER = _CHILD.format(module="estimator", cls="PoseEstimator")
_CHILD_ONNX = _CHILD.format(module="onnx_estimator", cls="OnnxPoseEstimator")


def bench_startup(model_cfg, loss_cfg, optim_cfg, threads: int, reps: int) -> dict:
    import lightning as L

    from vs_lightning.models.module import PoseRegressor

    tmp = Path(tempfile.mkdtemp(prefix="bench_model_"))
    model = PoseRegressor(net=model_cfg, loss=loss_cfg, optimizer=optim_cfg)
    trainer = L.Trainer(accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, max_steps=0)
    trainer.strategy.connect(model)
    trainer.save_checkpoint(tmp / "preset.ckpt")
    env = dict(os.environ, OMP_NUM_THREADS=str(threads),
               PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["VS_LIGHTNING_CACHE"] = str(tmp / "cache")

    def run(child: str) -> dict:
        walls, parts = [], []
        for _ in range(reps):
            t = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", child, str(tmp / "preset.ckpt")], env=env,
                                 capture_output=True, text=True, check=True)
            walls.append(time.perf_counter() - t)
            parts.append([float(v) for v in out.stdout.split()[-4:]])
        i = walls.index(statistics.median(walls)) if reps % 2 else 0
        out = {"wall_s": round(statistics.median(walls), 3), "import_s": round(parts[i][0], 3),
               "load_s": round(parts[i][1], 3), "first_predict_s": round(parts[i][2], 3),
               "torch_imported": bool(parts[i][3])}
        return out

    res = run(_CHILD_EAGER)
    res["ckpt_MB"] = round((tmp / "preset.ckpt").stat().st_size / 1e6, 1)
    subprocess.run([sys.executable, "-c", _CHILD_ONNX, str(tmp / "preset.ckpt")], env=env, capture_output=True,
                   check=True)  # first use: exports the graphs into the cache (needs torch, once)
    res["onnx"] = run(_CHILD_ONNX)  # warm cache: numpy + OpenCV + onnxruntime only
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(REPO / "outputs" / "bench" / "model.json"))
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--ckpt", default=None,
                    help="checkpoint for the servo-step rows: a path or 'shipped' (default: the shipped model)")
    args = ap.parse_args(argv)
    from vs_lightning.models.release import SHIPPED_WEIGHTS

    shipped = args.ckpt in (None, "shipped")
    ckpt = SHIPPED_WEIGHTS if shipped else Path(args.ckpt)
    if not shipped and not ckpt.is_file():
        ap.error(f"--ckpt {args.ckpt}: no such checkpoint file (a path, or 'shipped')")

    import torch

    torch.set_num_threads(args.threads)
    q = args.quick
    model_cfg, loss_cfg, optim_cfg, size, batch = _preset()
    paper_cfg = {"_target_": "vs_lightning.models.flownet.FlowNetSPose", "width": 1.0,
                 "image_size": [384, 512], "fc_dim": 1024, "dropout": 0.5}
    res = {
        "threads": args.threads,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "torch": torch.__version__},
        "inference_paper": bench_inference(paper_cfg, [384, 512], 3 if q else 10),
        "inference_cpu_preset": bench_inference(model_cfg, size, 10 if q else 50),
        "training_cpu_preset": bench_training(model_cfg, loss_cfg, optim_cfg, size, batch, 3 if q else 10),
        "startup_cpu_preset": bench_startup(model_cfg, loss_cfg, optim_cfg, args.threads, 1 if q else 3),
        "targets": {"inference_ms": 10, "training_pairs_per_s": 100, "startup_s": 2, "servo_step_ms": 8},
    }
    if ckpt.is_file():  # the shipped model may be absent from a stripped install: no servo-step rows
        torch.set_num_threads(1)  # the servo controller's setting
        res["servo_step_1_thread"] = bench_servo_step(str(ckpt), 1, 20 if q else 100)
        res["servo_step_1_thread"]["checkpoint"] = str(ckpt)
        torch.set_num_threads(args.threads)
    ip, ic, tr, st = (res[k] for k in ("inference_paper", "inference_cpu_preset", "training_cpu_preset",
                                       "startup_cpu_preset"))
    rows = [
        ("inference, paper FlowNetS 512x384", f"{ip['ms_per_pair']:.1f} ms/pair", "-"),
        (f"inference, CPU preset {ic['model']} {ic['image_size'][1]}x{ic['image_size'][0]}",
         f"{ic['ms_per_pair']:.1f} ms/pair", "<= 10 ms"),
        (f"training, CPU preset (batch {tr['batch']})", f"{tr['pairs_per_s']:.0f} pairs/s ({tr['ms_per_step']:.0f} ms/step)",
         ">= 100 pairs/s"),
        ("start-up to first prediction, eager", f"{st['wall_s']:.2f} s (import {st['import_s']:.2f}, load {st['load_s']:.2f},"
         f" predict {st['first_predict_s']:.2f})", "<= 2 s"),
        ("start-up to first prediction, onnx (cached graphs)",
         f"{st['onnx']['wall_s']:.2f} s (import {st['onnx']['import_s']:.2f}, load {st['onnx']['load_s']:.2f}, "
         f"predict {st['onnx']['first_predict_s']:.2f}; torch imported: {st['onnx']['torch_imported']})", "<= 2 s"),
    ]
    if "servo_step_1_thread" in res:
        sv = res["servo_step_1_thread"]
        rows += [(f"servo step (estimate), 1 thread, eager {sv['model']}", f"{sv['ms_eager']:.1f} ms", "-"),
                 ("servo step (estimate), 1 thread, onnx + desired encoded once",
                  f"{sv['ms_onnx']:.1f} ms ({sv['speedup']:.2f}x, max pose diff {sv['max_pose_diff']:.1e})",
                  "<= 8 ms")]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"bench_model ({args.threads} threads, {os.cpu_count()} CPUs)")
    print(f"{'measure'.ljust(w0)}  {'result'.ljust(w1)}  target")
    for a, b, c in rows:
        print(f"{a.ljust(w0)}  {b.ljust(w1)}  {c}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
