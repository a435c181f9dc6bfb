"""Run every benchmark script and merge their JSON into one file (``make bench``).

    python benchmarks/run_all.py [--out outputs/bench/bench.json] [--ckpt outputs/train/checkpoints/best.ckpt]

Sections: network inference (paper size and CPU preset), training pairs/s, start-up
(``bench_model.py``); data-loader pairs/s (``bench_data.py``); render ms/frame and SAPIEN
start-up (``bench_render.py``); servo ms/iteration per controller split render / estimate /
control (``bench_controllers.py``; the CNN row needs a checkpoint).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="outputs/bench/bench.json")
    ap.add_argument("--ckpt", default="outputs/train/checkpoints/best.ckpt")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jobs = {
        "render": [str(HERE / "bench_render.py"), "--out", str(out.parent / "render.json")],
        "model": [str(HERE / "bench_model.py"), "--out", str(out.parent / "model.json")] + (["--quick"] if args.quick else []),
        "data": [str(HERE / "bench_data.py"), str(out.parent / "data.json")] + (["--batches", "4"] if args.quick else []),
        "controllers": [str(HERE / "bench_controllers.py"), str(out.parent / "controllers.json")]
        + (["--ckpt", args.ckpt] if Path(args.ckpt).is_file() else []),
    }
    merged, failed = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                      "machine": f"{sys.platform}, {__import__('os').cpu_count()} cores"}, []
    for name, cmd in jobs.items():
        print(f"\n=== {name}: {' '.join(Path(c).name if c.endswith('.py') else c for c in cmd)}", flush=True)
        t0 = time.time()
        p = subprocess.run([sys.executable, *cmd])
        if p.returncode != 0:
            failed.append(name)
            continue
        js = out.parent / f"{name}.json"
        merged[name] = json.loads(js.read_text()) if js.is_file() else {}
        merged[name]["_seconds"] = round(time.time() - t0, 1)
    out.write_text(json.dumps(merged, indent=2))
    print(f"\nwrote {out}" + (f"; FAILED: {failed}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
