"""Throughput of `PairDataModule`'s train loader, in pairs per second.

Builds a fake 7-Scenes tree in a temporary folder (640×480 colour PNGs with camera-like
texture and noise, uint16 depth, 7-Scenes-format poses and splits), then times the train
loader (colour + depth, as the CPU preset reads them) at 128×96 and 512×384 input with 1 and 2
workers: without jitter, with colour jitter on the batch after transfer (the default; the
loader only draws it, the time the batch jitter takes on the CPU is reported beside) and with
the jitter in the workers (``jitter_on=loader``, the former way), and with a warm
``data.frame_cache`` (frames kept decoded and resized as .npy after a first pass). Reports
pairs/s and pairs/s per worker; the first batch (worker start-up) is timed separately.

    python benchmarks/bench_data.py [outputs/bench/data.json] [--batches 8] [--batch-size 16]

Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:
    import vs_lightning  # noqa: F401
except ImportError:  # running from a checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import cv2  # noqa: E402
import torch  # noqa: E402

from vs_lightning.data.datamodule import PairDataModule  # noqa: E402
from vs_lightning.data.files import write_color, write_pose, write_split  # noqa: E402
from vs_lightning.data.layout import frame_path, sequence_dir_name  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frames import camera_like_rgb, kinect_like_depth_mm  # noqa: E402

JITTER = {"brightness": 0.2, "contrast": 0.2, "saturation": 0.2, "hue": 0.02}


def make_fake_tree(root: Path, train_frames: int = 48, test_frames: int = 8,
                   hw: tuple[int, int] = (480, 640), distinct: int = 8, seed: int = 0) -> Path:
    """One scene ``bench``: seq-01 (train) and seq-02 (test), ``distinct`` images reused."""
    rng = np.random.default_rng(seed)
    scene = root / "bench"
    scene.mkdir(parents=True, exist_ok=True)
    write_split(scene / "TrainSplit.txt", [1])
    write_split(scene / "TestSplit.txt", [2])
    src = root / "_src"
    src.mkdir(exist_ok=True)
    for k in range(distinct):
        write_color(src / f"{k}.color.png", camera_like_rgb(rng, hw))
        cv2.imwrite(str(src / f"{k}.depth.png"), kinect_like_depth_mm(rng, hw))  # uint16 mm, 65535 holes
    for seq, n in ((1, train_frames), (2, test_frames)):
        d = scene / sequence_dir_name(seq)
        d.mkdir(exist_ok=True)
        t = np.zeros(3)
        for f in range(n):
            T = np.eye(4)
            c, s = np.cos(0.01 * f), np.sin(0.01 * f)
            T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
            t = t + rng.normal(0, 0.01, 3)
            T[:3, 3] = t
            write_pose(frame_path(d, f, "pose"), T)
            shutil.copyfile(src / f"{f % distinct}.color.png", frame_path(d, f, "color"))
            shutil.copyfile(src / f"{f % distinct}.depth.png", frame_path(d, f, "depth"))
    shutil.rmtree(src)
    return root


def measure(root: Path, image_size: tuple[int, int], num_workers: int, batch_size: int,
            batches: int, jitter: dict | None, jitter_on: str = "batch", depth: bool = True,
            frame_cache: Path | None = None) -> dict:
    dm = PairDataModule(root, scenes="all", max_gap=10, image_size=image_size,
                        batch_size=batch_size, num_workers=num_workers, seed=0, jitter=jitter,
                        pin_memory=False, jitter_on=jitter_on, return_depth=depth, frame_cache=frame_cache)
    dm.setup("fit")
    loader = dm.train_dataloader()
    t0 = time.perf_counter()
    it = iter(loader)
    next(it)
    first = time.perf_counter() - t0
    t1 = time.perf_counter()
    n, kept = 0, []
    for _ in range(batches):
        b = next(it)
        n += len(b["index"])
        kept.append(b)
    dt = time.perf_counter() - t1
    del it, loader
    # jitter_on=batch: the jitter runs on the training device after transfer; time it here on the CPU
    t2 = time.perf_counter()
    for b in kept:
        dm.on_after_batch_transfer(b, 0)
    device_ms = 1000 * (time.perf_counter() - t2) / max(len(kept), 1)
    workers = max(num_workers, 1)
    return {"image_size_hw": list(image_size), "width_x_height": f"{image_size[1]}x{image_size[0]}",
            "num_workers": num_workers, "jitter": jitter is not None, "jitter_on": jitter_on if jitter else "-",
            "frame_cache": frame_cache is not None,
            "depth": depth, "batch_size": batch_size, "batches": batches, "pairs": n, "seconds": dt,
            "pairs_per_s": n / dt, "pairs_per_s_per_worker": n / dt / workers, "first_batch_s": first,
            "batch_jitter_ms_per_batch_cpu": round(device_ms, 2) if jitter and jitter_on == "batch" else None}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", default="outputs/bench/data.json", help="JSON output path")
    ap.add_argument("--batches", type=int, default=8, help="timed batches per setting")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-jitter", action="store_true", help="skip the rows with colour jitter")
    args = ap.parse_args(argv)

    sizes = [(96, 128), (384, 512)]
    # (jitter, jitter_on): none; on the batch after transfer (the default); in the workers (before)
    modes = [(None, "batch")] + ([] if args.no_jitter else [(JITTER, "batch"), (JITTER, "loader")])
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_data_") as tmp:
        t0 = time.perf_counter()
        root = make_fake_tree(Path(tmp))
        build_s = time.perf_counter() - t0
        png_kb = os.path.getsize(root / "bench" / "seq-01" / "frame-000000.color.png") / 1024
        for hw in sizes:
            for jitter, mode in modes:
                for w in args.workers:
                    rows.append(measure(root, hw, w, args.batch_size, args.batches, jitter, mode))
                    r = rows[-1]
                    print(f"  {r['width_x_height']:>8} workers={w} jitter={r['jitter_on']:6} "
                          f"{r['pairs_per_s']:8.1f} pairs/s", file=sys.stderr, flush=True)
            # data.frame_cache: a pass fills it (every train frame), the measured pass reads it
            cache = Path(tmp) / f"frame_cache_{hw[1]}x{hw[0]}"
            measure(root, hw, 1, args.batch_size, 6, JITTER, "batch", frame_cache=cache)
            for w in args.workers:
                rows.append(measure(root, hw, w, args.batch_size, args.batches, JITTER, "batch", frame_cache=cache))
                r = rows[-1]
                print(f"  {r['width_x_height']:>8} workers={w} frame cache {r['pairs_per_s']:8.1f} pairs/s",
                      file=sys.stderr, flush=True)

    header = (f"{'input WxH':>10} | {'workers':>7} | {'jitter':>6} | {'cache':>5} | {'pairs/s':>8} | {'per worker':>10} | "
              f"{'batch jitter ms':>15} | {'first batch s':>13}")
    print(f"PairDataModule train loader, fake 7-Scenes 640x480 PNGs ({png_kb:.0f} KiB each) + uint16 depth, "
          f"batch {args.batch_size}, {os.cpu_count()} CPUs; jitter: - none, batch = after transfer (default), "
          "loader = in the workers")
    print(header)
    print("-" * len(header))
    for r in rows:
        bj = "-" if r["batch_jitter_ms_per_batch_cpu"] is None else f"{r['batch_jitter_ms_per_batch_cpu']:.1f}"
        print(f"{r['width_x_height']:>10} | {r['num_workers']:>7} | {r['jitter_on']:>6} | "
              f"{'warm' if r['frame_cache'] else '-':>5} | "
              f"{r['pairs_per_s']:8.1f} | {r['pairs_per_s_per_worker']:10.1f} | {bj:>15} | {r['first_batch_s']:13.2f}")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "data_loader",
        "source_image_hw": [480, 640], "source_png_kib": png_kb, "tree_build_s": build_s,
        "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(), "torch": torch.__version__, "opencv": cv2.__version__,
        "rows": rows,
    }, indent=2) + "\n")
    print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
