"""PNG decoders side by side on the same 7-Scenes-like frames: 640×480 8-bit colour and 16-bit
depth, written by ``cv2.imwrite`` with its default compression (see ``frames.py``).

Each decoder that is installed is timed from the file on disk (read + decode + whatever makes
its output what the loader needs: H×W×3 uint8 RGB, H×W uint16 depth) and checked bit for bit
against OpenCV's output (``cv2.imread`` + BGR→RGB; ``IMREAD_UNCHANGED`` for depth). Also times
``vs_lightning.data.files.read_color`` / ``read_depth_raw`` with the decoder the loader picks.

    python benchmarks/bench_decode.py [outputs/bench/decode.json] [--frames 8] [--reps 15]

Prints a table (ms per PNG: median over frames of the per-frame median, and the minimum: on a
shared machine the minimum is the cleaner number) and writes JSON. One thread: a loader worker
decodes on one core. Decoders are timed round robin, so load from other jobs hits them alike.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:
    import vs_lightning  # noqa: F401
except ImportError:  # running from a checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import cv2  # noqa: E402

from frames import camera_like_rgb, kinect_like_depth_mm  # noqa: E402
from vs_lightning.data import files  # noqa: E402


def _read(p: str) -> bytes:
    with open(p, "rb") as fh:
        return fh.read()


def candidates() -> dict[str, dict]:
    """name → {"version", "color": f(path) → RGB, "depth": f(path) → uint16} for what imports."""
    out: dict[str, dict] = {
        "opencv (cv2.imread)": {
            "version": cv2.__version__,
            "color": lambda p: cv2.cvtColor(cv2.imread(p, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB),
            "depth": lambda p: cv2.imread(p, cv2.IMREAD_UNCHANGED),
        },
    }
    try:
        import pyspng

        # pyspng has no G16 output: 16-bit grey comes back as grey+alpha (GA16); keep channel 0
        out["pyspng (libspng)"] = {
            "version": pyspng.__version__,
            "color": lambda p: pyspng.load(_read(p)),
            "depth": lambda p: np.ascontiguousarray(pyspng.load(_read(p))[..., 0]),
        }
    except ImportError:
        pass
    try:
        import PIL
        from PIL import Image

        def pil(p):
            with Image.open(p) as im:
                return np.asarray(im)

        out["pillow"] = {"version": PIL.__version__, "color": pil, "depth": pil}
    except ImportError:
        pass
    try:
        import imagecodecs

        out["imagecodecs png (libpng)"] = {
            "version": f"{imagecodecs.__version__} (libpng {imagecodecs.png_version()})",
            "color": lambda p: imagecodecs.png_decode(_read(p)),
            "depth": lambda p: imagecodecs.png_decode(_read(p)),
        }
        # imagecodecs' libspng has no G16 output (G8, RGB8, RGBA8, RGBA16): colour only
        out["imagecodecs spng (libspng)"] = {
            "version": f"{imagecodecs.__version__} (libspng {imagecodecs.spng_version()})",
            "color": lambda p: imagecodecs.spng_decode(_read(p)),
            "depth": None,
        }
    except ImportError:
        pass
    out[f"vs_lightning.data.files ({files.png_decoder()})"] = {
        "version": "", "color": files.read_color, "depth": files.read_depth_raw}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", default="outputs/bench/decode.json")
    ap.add_argument("--frames", type=int, default=8, help="distinct frames of each kind")
    ap.add_argument("--reps", type=int, default=15, help="timed decodes per frame and decoder")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    rows, sizes = [], {}
    with tempfile.TemporaryDirectory(prefix="bench_decode_") as tmp:
        paths = {"color": [], "depth": []}
        for k in range(args.frames):
            c, d = os.path.join(tmp, f"{k}.color.png"), os.path.join(tmp, f"{k}.depth.png")
            files.write_color(c, camera_like_rgb(rng))
            cv2.imwrite(d, kinect_like_depth_mm(rng))
            paths["color"].append(c)
            paths["depth"].append(d)
        sizes = {kind: float(np.mean([os.path.getsize(p) for p in ps]) / 1024) for kind, ps in paths.items()}
        ref = {"color": [cv2.cvtColor(cv2.imread(p), cv2.COLOR_BGR2RGB) for p in paths["color"]],
               "depth": [cv2.imread(p, cv2.IMREAD_UNCHANGED) for p in paths["depth"]]}
        timed = []  # (name, version, kind, fn) of each decoder that gives an array
        for name, dec in candidates().items():
            for kind in ("color", "depth"):
                fn = dec[kind]
                if fn is None:
                    rows.append({"decoder": name, "version": dec["version"], "kind": kind, "identical": None,
                                 "ms_median": None, "ms_min": None, "note": "no 16-bit grey output"})
                    continue
                try:
                    same = all(np.array_equal(fn(p), r) and fn(p).dtype == r.dtype
                               for p, r in zip(paths[kind], ref[kind]))
                except Exception as exc:  # a decoder that cannot read the format at all
                    rows.append({"decoder": name, "version": dec["version"], "kind": kind, "identical": False,
                                 "ms_median": None, "ms_min": None, "note": f"{type(exc).__name__}: {exc}"})
                    continue
                rows.append({"decoder": name, "version": dec["version"], "kind": kind, "identical": same,
                             "note": ""})
                timed.append((rows[-1], fn))
        # round robin (rep → frame → decoder): on a shared machine a burst of load hits every
        # decoder alike instead of whichever happens to run then
        times = [[[] for _ in paths["color"]] for _ in timed]
        for _ in range(args.reps):
            for f in range(args.frames):
                for k, (row, fn) in enumerate(timed):
                    p = paths[row["kind"]][f]
                    t0 = time.perf_counter()
                    fn(p)
                    times[k][f].append(time.perf_counter() - t0)
        for (row, _), ts in zip(timed, times):
            row["ms_median"] = 1000 * float(np.median([np.median(t) for t in ts]))
            row["ms_min"] = 1000 * float(np.min([np.min(t) for t in ts]))

    print(f"PNG decoders, 640x480, {args.frames} frames x {args.reps} decodes each, 1 thread, "
          f"colour {sizes['color']:.0f} KiB, depth {sizes['depth']:.0f} KiB per PNG (cv2.imwrite defaults)")
    header = f"{'decoder':36} | {'colour ms':>9} | {'(min)':>6} | {'= cv2':>5} | {'depth ms':>8} | {'(min)':>6} | {'= cv2':>5}"
    print(header)
    print("-" * len(header))
    by = {}
    for r in rows:
        by.setdefault(r["decoder"], {})[r["kind"]] = r

    def cell(r, key, width):
        return f"{'-':>{width}}" if r is None or r[key] is None else f"{r[key]:{width}.2f}"

    def same(r):
        return f"{'-':>5}" if r is None or r["identical"] is None else f"{'yes' if r['identical'] else 'NO':>5}"

    for name, kinds in by.items():
        c, d = kinds.get("color"), kinds.get("depth")
        print(f"{name:36} | {cell(c, 'ms_median', 9)} | {cell(c, 'ms_min', 6)} | {same(c)} | "
              f"{cell(d, 'ms_median', 8)} | {cell(d, 'ms_min', 6)} | {same(d)}")
    result = {"benchmark": "png_decoders", "image_hw": [480, 640], "frames": args.frames, "reps": args.reps,
              "png_kib": sizes, "loader_decoder": files.png_decoder(), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
