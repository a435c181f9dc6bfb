"""Run every benchmark script and merge their JSON into one file (``make bench``).

    python benchmarks/run_all.py [--out outputs/bench/bench.json] [--ckpt outputs/train/checkpoints/best.ckpt]
                                 [--quick] [--only decode data]

Sections: network inference (paper size and CPU preset), training pairs/s, start-up
(``bench_model.py``); PNG decoders side by side (``bench_decode.py``); data-loader pairs/s, old
path against new, cold and with a warm frame cache (``bench_data.py``); render ms/frame and SAPIEN
start-up (``bench_render.py``); servo ms/iteration per controller split render / estimate /
control (``bench_controllers.py``; the CNN row needs a checkpoint); the CPU preset's real training
step split loader / forward / backward / optimiser, 1 vs 2 torch threads (``bench_train_step.py``;
needs the pipeline's ``data/synthetic``).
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
    ap.add_argument("--ckpt", default="outputs/train/checkpoints/best.ckpt",
                    help="the CNN controller's checkpoint (default: the pipeline's; the shipped model without one)")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--only", nargs="+", metavar="SECTION",
                    help="run only these sections (render model decode data controllers train_step)")
    args = ap.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jobs = {
        "render": [str(HERE / "bench_render.py"), "--out", str(out.parent / "render.json")],
        "model": [str(HERE / "bench_model.py"), "--out", str(out.parent / "model.json")] + (["--quick"] if args.quick else []),
        "decode": [str(HERE / "bench_decode.py"), str(out.parent / "decode.json")] + (["--reps", "5"] if args.quick else []),
        "data": [str(HERE / "bench_data.py"), str(out.parent / "data.json")] + (["--batches", "4"] if args.quick else []),
        # one thread, as the CNN controller runs (its estimate's budget is per iteration on one thread);
        # a fresh clone has no pipeline checkpoint: the shipped model, and the table says which
        "controllers": [str(HERE / "bench_controllers.py"), str(out.parent / "controllers.json"), "--threads", "1",
                        "--ckpt", args.ckpt if Path(args.ckpt).is_file() else "shipped"],
    }
    if Path("data/synthetic").is_dir():  # the preset's real training step needs the rendered data
        jobs["train_step"] = [str(HERE / "bench_train_step.py"), "--data", "data/synthetic", "--settings", "1x1", "2x1",
                              "--out", str(out.parent / "train_step.json")] + (["--steps", "5"] if args.quick else [])
    if args.only:
        unknown = sorted(set(args.only) - set(jobs))
        if unknown:
            ap.error(f"--only {' '.join(unknown)}: expected sections among {' '.join(jobs)}")
        jobs = {k: v for k, v in jobs.items() if k in args.only}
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
    table = summary_table(merged)
    out.with_suffix(".md").write_text(table)
    print("\n" + table)
    print(f"wrote {out} and {out.with_suffix('.md')}" + (f"; FAILED: {failed}" if failed else ""))
    return 1 if failed else 0


def summary_table(merged: dict) -> str:
    """One markdown table of the headline numbers of every benchmark that ran."""
    rows = []
    m = merged.get("model", {})
    if m:
        ip, ic, tr, st = (m.get(k, {}) for k in ("inference_paper", "inference_cpu_preset",
                                                 "training_cpu_preset", "startup_cpu_preset"))
        rows += [
            (f"network inference, paper {ip.get('model')} {ip.get('image_size', ['?', '?'])[1]}x"
             f"{ip.get('image_size', ['?', '?'])[0]}, batch 1", f"{ip.get('ms_per_pair', float('nan')):.1f} ms/pair"),
            (f"network inference, CPU preset {ic.get('model')} {ic.get('image_size', ['?', '?'])[1]}x"
             f"{ic.get('image_size', ['?', '?'])[0]}, batch 1", f"{ic.get('ms_per_pair', float('nan')):.1f} ms/pair"),
            (f"training, CPU preset, batch {tr.get('batch')}",
             f"{tr.get('pairs_per_s', float('nan')):.0f} pairs/s ({tr.get('ms_per_step', float('nan')):.0f} ms/step)"),
            ("start-up to the first CNN prediction, eager (torch)", f"{st.get('wall_s', float('nan')):.2f} s"),
        ]
        if "onnx" in st:
            rows.append(("start-up to the first CNN prediction, onnx (cached graphs, no torch)",
                         f"{st['onnx']['wall_s']:.2f} s"))
        sv = m.get("servo_step_1_thread")
        if sv:
            rows += [("CNN servo step (preprocess + network + pose), 1 thread: eager vs onnx (desired encoded once)",
                      f"{sv['ms_eager']:.1f} ms vs {sv['ms_onnx']:.1f} ms ({sv['speedup']:.2f}x; poses agree to "
                      f"{sv['max_pose_diff']:.0e})")]
    dec = merged.get("decode", {})
    by_decoder: dict[str, dict] = {}
    for r in dec.get("rows", []):
        by_decoder.setdefault(r["decoder"], {})[r["kind"]] = r

    def _ms(r):
        if r is None or r.get("ms_median") is None:
            return "-"
        same = "" if r.get("identical") else " (NOT identical to cv2)"
        return f"{r['ms_median']:.2f} ms (min {r['ms_min']:.2f}){same}"

    for name, kinds in by_decoder.items():
        rows.append((f"PNG decode 640x480 {name}: colour / uint16 depth",
                     f"{_ms(kinds.get('color'))} / {_ms(kinds.get('depth'))}"))
    train_pps = m.get("training_cpu_preset", {}).get("pairs_per_s") if m else None
    for r in merged.get("data", {}).get("rows", []):
        ratio = ""
        if train_pps and tuple(r.get("image_size_hw", ())) == tuple(m["training_cpu_preset"].get("image_size", ())):
            ratio = f"; loader / CPU-preset training = {r['pairs_per_s'] / train_pps:.1f}"
        extra = (f", batch jitter {r['batch_jitter_ms_per_batch_cpu']:.1f} ms/batch on the CPU"
                 if r.get("batch_jitter_ms_per_batch_cpu") is not None else "")
        path = f"{r['path']} path ({r.get('decoder')}), " if r.get("path") else ""
        cpu = f", {r['pairs_per_cpu_s']:.0f} per CPU-s" if r.get("pairs_per_cpu_s") is not None else ""
        rows.append((f"data loader {r['width_x_height']} + depth, {path}workers {r['num_workers']}, "
                     f"jitter {r.get('jitter_on', r['jitter'])}" + (", warm frame cache" if r.get("frame_cache") else ", cold"),
                     f"{r['pairs_per_s']:.0f} pairs/s ({r.get('pairs_per_s_per_worker', float('nan')):.0f} per worker"
                     f"{cpu}{extra}{ratio})"))
    rd = merged.get("render", {})
    for r in rd.get("render", []):
        rows.append((f"render {r['size']} (SAPIEN, CPU)", f"{r['ms_per_frame']:.1f} ms/frame"))
    if "first_scene_and_render_s" in rd:
        rows.append(("render start-up (first scene + frame)", f"{rd['first_scene_and_render_s']:.1f} s"))
    c = merged.get("controllers", {})
    where = [str(x) for x in (c.get("scene"), c.get("tier"), c.get("threads") and f"{c['threads']} thread(s)") if x]
    for r in c.get("rows", []):
        ckpt = [f"ckpt {c['ckpt']}"] if c.get("ckpt") and r["controller"].startswith("cnn") else []
        rows.append((f"servo {r['controller']} ({', '.join(where + ckpt)}), ms/iteration",
                     f"{r['ms_total']:.1f} (render {r['ms_render']:.1f} / estimate {r['ms_estimate']:.1f} / "
                     f"control {r['ms_control']:.1f})"))
    lines = [f"# make bench — {merged.get('date')}, {merged.get('machine')}", "",
             "| measure | result |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
