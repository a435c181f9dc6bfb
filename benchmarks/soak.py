"""Soak test of the servo benchmark: every controller × every held-out scene × the hard tier.

    python benchmarks/soak.py [--episodes 20] [--tier hard] [--out outputs/soak] [--ckpt shipped]

Runs ``evaluate.py scene=all controller=all`` in this process (5 controllers × 6 scenes × 20 =
600 episodes by default; resumable: a rerun skips finished episodes) while a thread samples the resident memory
once a second. Writes ``soak.json``: episodes, failures by reason, unexpected exceptions (the
``unexpected error`` rows; their tracebacks are in ``errors.log``), RSS at start, after the
first scene, at the end and its peak, and the wall time. Exit status 1 if any exception was
unexpected or the memory grew by more than ``--max-growth-mb`` between the first scene and the end.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class RSSSampler(threading.Thread):
    """Resident set size (MB) of this process, sampled every ``period`` s."""

    def __init__(self, period: float = 1.0):
        super().__init__(daemon=True)
        import psutil

        self._proc, self.period, self.samples = psutil.Process(), period, []
        self._halt = threading.Event()

    def rss_mb(self) -> float:
        return self._proc.memory_info().rss / 2**20

    def run(self) -> None:
        while not self._halt.is_set():
            self.samples.append((time.time(), self.rss_mb()))
            self._halt.wait(self.period)

    def stop(self) -> None:
        self._halt.set()
        self.join()


def _reason(failure: str) -> str:
    """Failure reasons grouped: the method's own messages keep their first words only."""
    if failure.startswith("controller error: "):
        msg = failure[len("controller error: "):]
        return "controller error: " + msg.split(":")[0] + ": " + " ".join(msg.split(":", 1)[-1].split()[:4]) + " …"
    return failure


def soak(episodes: int, tier: str, out: Path, ckpt: str, camera=(160, 120)) -> dict:
    from hydra import compose, initialize_config_dir

    from vs_lightning.servo.evaluate import evaluate

    overrides = ["scene=all", "controller=all", f"tier={tier}", f"episodes={episodes}", f"out_dir={out}",
                 f"+controller.cnn.ckpt={ckpt}", "outputs.video=false", "outputs.plot_episodes=0",
                 f"camera.width={camera[0]}", f"camera.height={camera[1]}", f"paths.root_dir={ROOT}"]
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("evaluate", overrides=overrides)
    sampler = RSSSampler()
    start_mb = sampler.rss_mb()
    sampler.start()
    t0 = time.time()
    evaluate(cfg)
    wall = time.time() - t0
    sampler.stop()
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    rows = [r for r in rows if r["tier"] == tier]
    by_ctrl = Counter(r["controller"] for r in rows)
    failures = Counter(_reason(r["failure"]) for r in rows if r["failure"])
    unexpected = [r for r in rows if r["failure"].startswith("unexpected error")]
    mem = [m for _, m in sampler.samples]
    # RSS when each scene's last episode was written (its cached images' mtime)
    per_scene = {}
    for scene in dict.fromkeys(r["scene"] for r in rows):
        files = list((out / "cache").glob(f"*__{scene}_*.npz"))
        if files and sampler.samples:
            t_end = max(f.stat().st_mtime for f in files)
            per_scene[scene] = round(min(sampler.samples, key=lambda s: abs(s[0] - t_end))[1], 1)
    # "after the first scene": the sample at 1/5 of the run (the scenes take similar time)
    first_scene_mb = mem[len(mem) // 5] if mem else start_mb
    return {
        "command": "python benchmarks/soak.py " + " ".join(sys.argv[1:]),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "episodes": len(rows), "episodes_per_controller": dict(by_ctrl), "tier": tier,
        "success_rate": {c: sum(r["success"] == "True" for r in rows if r["controller"] == c) / n
                         for c, n in by_ctrl.items()},
        "failures_by_reason": dict(failures.most_common()),
        "unfailed_reason_missing": sum(1 for r in rows if r["success"] != "True" and not r["failure"]),
        "unexpected_exceptions": len(unexpected),
        "rss_mb": {"start": round(start_mb, 1), "after_first_fifth": round(first_scene_mb, 1),
                   "end": round(mem[-1] if mem else start_mb, 1), "peak": round(max(mem or [start_mb]), 1),
                   "after_each_scene": per_scene},
        "wall_s": round(wall, 1),
        "note": "episodes resumed from an earlier run are counted but not re-timed" if wall < len(rows) * 0.05 else "",
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--tier", default="hard")
    ap.add_argument("--out", default="outputs/soak")
    ap.add_argument("--ckpt", default="shipped", help="the cnn controller's checkpoint (default: the shipped model)")
    ap.add_argument("--max-growth-mb", type=float, default=200.0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = soak(args.episodes, args.tier, out, args.ckpt)
    (out / "soak.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    growth = result["rss_mb"]["end"] - result["rss_mb"]["after_first_fifth"]
    ok = result["unexpected_exceptions"] == 0 and result["unfailed_reason_missing"] == 0 and growth <= args.max_growth_mb
    print(f"soak {'passed' if ok else 'FAILED'}: {result['episodes']} episodes, {result['unexpected_exceptions']} "
          f"unexpected exceptions, RSS {result['rss_mb']['after_first_fifth']:.0f} → {result['rss_mb']['end']:.0f} MB "
          f"(peak {result['rss_mb']['peak']:.0f} MB)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
