"""Run independent shell commands side by side, a few at a time (the pipeline's benchmark stage).

    python -m vs_lightning.side_by_side --jobs 2 -- "python evaluate.py ..." "python evaluate.py ..."

Why: the benchmark stage is several ``evaluate.py`` runs into separate folders, each a single
process that keeps about one core busy; DVC runs a stage's commands one after another, so on a
2-core machine half of it idles. Commands start in the order given, at most ``--jobs`` at once;
each one's output goes to its own log (``--logs``), and one line per start and end is printed.
The first command that fails stops the others (SIGTERM to their process groups: ``evaluate.py``
runs resume from their ``episodes.csv``, so nothing written is lost), its log's tail is printed
and its exit status is returned. Commands must not write to the same files.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["run_side_by_side", "main"]


def _tail(path: Path, lines: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def run_side_by_side(commands: list[str], jobs: int = 2, logs: str | os.PathLike = "outputs/logs/side_by_side",
                     poll_s: float = 0.5) -> int:
    """Run shell ``commands``, at most ``jobs`` at once; 0 when all succeed, else the exit status
    of the first that failed (the others are stopped). Each command's stdout and stderr go to
    ``logs/<k>.log`` (k = its position, from 1)."""
    if jobs < 1:
        raise ValueError(f"jobs={jobs}: expected at least 1")
    log_dir = Path(logs)
    log_dir.mkdir(parents=True, exist_ok=True)
    pending = list(enumerate(commands, start=1))
    running: dict[int, tuple[subprocess.Popen, float, Path, object]] = {}
    t_all = time.time()
    failed: tuple[int, int] | None = None
    try:
        while (pending or running) and failed is None:
            while pending and len(running) < jobs:
                k, cmd = pending.pop(0)
                log_path = log_dir / f"{k}.log"
                fh = open(log_path, "w")
                proc = subprocess.Popen(cmd, shell=True, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
                running[k] = (proc, time.time(), log_path, fh)
                print(f"[{k}/{len(commands)}] started: {cmd}  (log: {log_path})", flush=True)
            time.sleep(poll_s)
            for k in list(running):
                proc, t0, log_path, fh = running[k]
                rc = proc.poll()
                if rc is None:
                    continue
                fh.close()
                del running[k]
                print(f"[{k}/{len(commands)}] {'done' if rc == 0 else f'FAILED (exit {rc})'} in {time.time() - t0:.0f} s",
                      flush=True)
                if rc != 0 and failed is None:
                    failed = (k, rc)
    finally:
        for k, (proc, _, _, fh) in running.items():  # a failure elsewhere, or Ctrl-C: stop the rest
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            proc.wait()
            fh.close()
            print(f"[{k}/{len(commands)}] stopped", flush=True)
    if failed is not None:
        k, rc = failed
        print(f"error: command {k} failed (exit {rc}): {commands[k - 1]}\n--- last lines of {log_dir / f'{k}.log'}:\n"
              f"{_tail(log_dir / f'{k}.log')}", file=sys.stderr, flush=True)
        return rc
    print(f"all {len(commands)} commands done in {time.time() - t_all:.0f} s ({jobs} at a time)", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vs_lightning.side_by_side", description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="commands run at once (default 2: the 2-core machine)")
    ap.add_argument("--logs", default="outputs/logs/side_by_side", help="folder of the per-command logs")
    ap.add_argument("commands", nargs="+", help="shell commands (quote each one)")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        print(f"error: --jobs {args.jobs}: expected at least 1", file=sys.stderr)
        return 2
    # DVC (or a user's kill) stops this process with SIGTERM: stop the commands too (finally above)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    return run_side_by_side(args.commands, jobs=args.jobs, logs=args.logs)


if __name__ == "__main__":
    raise SystemExit(main())
