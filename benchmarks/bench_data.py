"""Throughput of `PairDataModule`'s train loader, in pairs per second, old path against new.

Builds a fake 7-Scenes tree in a temporary folder (640×480 colour PNGs with camera-like
texture and noise, Kinect-like uint16 depth — ``frames.py`` —, 7-Scenes-format poses and
splits), then times the train loader (colour + depth, as the CPU preset reads them) at 128×96
and 512×384 input with 1 and 2 workers, colour jitter drawn by the loader and applied to the
batch after transfer (the default; the time the batch jitter takes on the CPU is reported
beside), cold (every PNG decoded) and with a warm ``data.frame_cache`` (every frame stored
decoded and resized first). Each setting runs the old path (the per-frame code before the
cold-loader round and OpenCV decoding, :func:`code_path`) and the new one back to back.
``--all-modes`` adds rows without jitter and with the jitter in the workers. Reports pairs/s and
pairs/s per worker; the first batch (worker start-up) is timed separately.

    python benchmarks/bench_data.py [outputs/bench/data.json] [--batches 8] [--batch-size 16]

Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import contextlib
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
from vs_lightning.data.files import png_decoder, write_color, write_pose, write_split  # noqa: E402
from vs_lightning.data.pairs import SevenScenesPairs  # noqa: E402
from vs_lightning.data.layout import frame_path, sequence_dir_name  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frames import camera_like_rgb, kinect_like_depth_mm  # noqa: E402

JITTER = {"brightness": 0.2, "contrast": 0.2, "saturation": 0.2, "hue": 0.02}


# ----------------------------------------------------------------- the old path, to measure against
# SevenScenesPairs' per-frame work before the cold-loader round (commit 3bd21aa), kept verbatim:
# OpenCV decodes (VS_LIGHTNING_PNG_DECODER=cv2), depth converted to metres at full size then
# resized, colour normalised by preprocess_image, plain .npy cache entries (no digest).

def _old_decoded(self, seq, frame, kind, cache):
    from vs_lightning.data.files import read_color, read_depth
    from vs_lightning.preprocess import resize_image

    key = (id(seq), frame, kind)
    if cache is not None and key in cache:
        return cache[key]
    src = frame_path(seq.path, frame, kind)
    stored = self._cached_path(seq, frame, kind)
    out = None
    if stored is not None and stored.is_file():
        try:
            if stored.stat().st_mtime_ns >= src.stat().st_mtime_ns:
                out = np.load(stored)
        except (OSError, ValueError):
            out = None
    if out is None:
        if kind == "color":
            out = resize_image(read_color(src), self.image_size)
        else:
            out = read_depth(src)
            if self.image_size is not None and out.shape != self.image_size:
                out = cv2.resize(out, (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_NEAREST)
        if stored is not None:
            stored.parent.mkdir(parents=True, exist_ok=True)
            tmp = stored.with_name(f"{stored.stem}.{os.getpid()}.tmp.npy")
            np.save(tmp, out)
            os.replace(tmp, stored)
    if cache is not None:
        cache[key] = out
    return out


def _old_image(self, seq, frame, gen, cache=None):
    from vs_lightning.data.pairs import normalize_image, preprocess_image
    from vs_lightning.preprocess import image_to_float

    rgb = self._decoded(seq, frame, "color", cache)
    if self.color_jitter is None:
        return preprocess_image(rgb, None, self.mean)
    return normalize_image(self.color_jitter(image_to_float(rgb), generator=gen), self.mean)


@contextlib.contextmanager
def code_path(name: str):
    """``new``: the package as it is; ``old``: the methods above and OpenCV. The loader's workers
    are forked, so they inherit the patch and the environment variable."""
    from vs_lightning.data.files import PNG_DECODER_ENV
    from vs_lightning.data.pairs import SevenScenesPairs

    if name == "new":
        yield
        return
    saved = SevenScenesPairs._decoded, SevenScenesPairs._image, os.environ.get(PNG_DECODER_ENV)
    SevenScenesPairs._decoded, SevenScenesPairs._image = _old_decoded, _old_image
    os.environ[PNG_DECODER_ENV] = "cv2"
    try:
        yield
    finally:
        SevenScenesPairs._decoded, SevenScenesPairs._image = saved[:2]
        if saved[2] is None:
            os.environ.pop(PNG_DECODER_ENV, None)
        else:
            os.environ[PNG_DECODER_ENV] = saved[2]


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
    threads = torch.get_num_threads()
    if num_workers == 0:  # as in a worker (DataLoader gives each one torch thread): no intra-op threads
        torch.set_num_threads(1)
    t0 = time.perf_counter()
    it = iter(loader)
    next(it)
    first = time.perf_counter() - t0
    t1, c1 = time.perf_counter(), time.thread_time()
    n, kept = 0, []
    for _ in range(batches):
        b = next(it)
        n += len(b["index"])
        kept.append(b)
    dt = time.perf_counter() - t1
    # workers=0: the loading runs in this thread, so its CPU time is what one worker spends per
    # pair, whatever else the machine runs (wall time on a shared 2-core machine is not)
    cpu = time.thread_time() - c1 if num_workers == 0 else None
    torch.set_num_threads(threads)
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
            "cpu_ms_per_pair": None if cpu is None else 1000 * cpu / n,
            "pairs_per_cpu_s": None if cpu is None else n / cpu,
            "batch_jitter_ms_per_batch_cpu": round(device_ms, 2) if jitter and jitter_on == "batch" else None}


def fill_cache(root: Path, image_size: tuple[int, int], cache: Path) -> None:
    """Decode and store every train frame (colour and depth) in ``cache``."""
    ds = SevenScenesPairs(root, "all", split="train", max_gap=10, image_size=image_size, return_depth=True,
                          frame_cache=cache)
    for g in range(ds.num_frames):
        seq, frame = ds.frame_info(g)
        for kind in ("color", "depth"):
            ds._decoded(seq, frame, kind, None)


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", default="outputs/bench/data.json", help="JSON output path")
    ap.add_argument("--batches", type=int, default=8, help="timed batches per setting")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2],
                    help="0: in the main process, also timed in CPU time (pairs per CPU-second = "
                         "what one worker does on a core of its own)")
    ap.add_argument("--all-modes", action="store_true",
                    help="also the rows without jitter and with jitter in the workers (new path)")
    ap.add_argument("--frames", type=int, default=240,
                    help="train frames (copies of 8 distinct PNGs): enough that the pairs of a batch "
                         "rarely share a frame, as in a real 7-Scenes scene")
    args = ap.parse_args(argv)
    # one OpenCV thread (set before any worker forks): a worker's decode + resize run on its own
    # core, and the in-process CPU time then covers all of the loading work
    cv2.setNumThreads(1)

    sizes = [(96, 128), (384, 512)]
    # (jitter, jitter_on): on the batch after transfer (the default), old and new path; with
    # --all-modes also none and in the workers (jitter_on=loader, the former way), new path only
    modes = [(JITTER, "batch", ("old", "new"))]
    if args.all_modes:
        modes += [(None, "batch", ("new",)), (JITTER, "loader", ("new",))]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_data_") as tmp:
        t0 = time.perf_counter()
        root = make_fake_tree(Path(tmp), train_frames=args.frames)
        build_s = time.perf_counter() - t0
        png_kb = os.path.getsize(root / "bench" / "seq-01" / "frame-000000.color.png") / 1024
        depth_kb = os.path.getsize(root / "bench" / "seq-01" / "frame-000000.depth.png") / 1024

        def run(path, hw, w, jitter, mode, cache=None):
            with code_path(path):
                r = measure(root, hw, w, args.batch_size, args.batches, jitter, mode, frame_cache=cache)
            r["path"] = path
            r["decoder"] = "cv2" if path == "old" else png_decoder()
            rows.append(r)
            print(f"  {r['width_x_height']:>8} {path} workers={w} jitter={r['jitter_on']:6} "
                  f"cache={'warm' if cache else '-':4} {r['pairs_per_s']:8.1f} pairs/s", file=sys.stderr, flush=True)

        for hw in sizes:
            for jitter, mode, paths in modes:
                for w in args.workers:
                    for path in paths:  # old then new, back to back: load from other jobs hits both
                        run(path, hw, w, jitter, mode)
            # data.frame_cache warm: every train frame decoded and stored first, once per size and
            # path (each path its own entry format)
            caches = {path: Path(tmp) / f"frame_cache_{path}" for path in ("old", "new")}
            for path, cache in caches.items():
                with code_path(path):
                    fill_cache(root, hw, cache)
            for w in args.workers:
                for path, cache in caches.items():
                    run(path, hw, w, JITTER, "batch", cache)

    header = (f"{'input WxH':>10} | {'path':>4} | {'decoder':>7} | {'workers':>7} | {'jitter':>6} | {'cache':>5} | "
              f"{'pairs/s':>8} | {'per worker':>10} | {'per CPU-s':>9} | {'batch jitter ms':>15} | {'first batch s':>13}")
    print(f"PairDataModule train loader (colour + depth), fake 7-Scenes 640x480 PNGs ({png_kb:.0f} KiB colour, "
          f"{depth_kb:.0f} KiB uint16 depth), {args.frames} train frames, batch {args.batch_size}, {os.cpu_count()} CPUs; "
          "path: old = before the cold-loader round (OpenCV, full-size depth conversion, preprocess_image), "
          "new = now; jitter: - none, batch = after transfer (default), loader = in the workers; "
          "cache: - cold (PNG decoded), warm = data.frame_cache filled")
    print(header)
    print("-" * len(header))
    for r in rows:
        bj = "-" if r["batch_jitter_ms_per_batch_cpu"] is None else f"{r['batch_jitter_ms_per_batch_cpu']:.1f}"
        print(f"{r['width_x_height']:>10} | {r['path']:>4} | {r['decoder']:>7} | {r['num_workers']:>7} | {r['jitter_on']:>6} | "
              f"{'warm' if r['frame_cache'] else '-':>5} | "
              f"{r['pairs_per_s']:8.1f} | {r['pairs_per_s_per_worker']:10.1f} | "
              f"{'-' if r['pairs_per_cpu_s'] is None else format(r['pairs_per_cpu_s'], '.1f'):>9} | "
              f"{bj:>15} | {r['first_batch_s']:13.2f}")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "data_loader",
        "source_image_hw": [480, 640], "source_png_kib": png_kb, "tree_build_s": build_s,
        "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(), "torch": torch.__version__, "opencv": cv2.__version__,
        "train_frames": args.frames, "source_depth_png_kib": depth_kb,
        "rows": rows,
    }, indent=2) + "\n")
    print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
