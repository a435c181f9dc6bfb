# @package _global_
# CPU preset — the default (`python train.py`) and `make demo`'s: the synthetic renders at their
# native 128x96 (the pipeline renders them with trajectory=mixed: half handheld walks, half
# servo-shaped convergence paths), flownetc_rigid (FlowNetC matching at 1/8 and again at 1/4,
# a least-squares rigid-flow pose head on predicted flow, inverse depth and confidence; see
# docs/model.md), batch 32, 1,200 Adam steps (lr 1e-3, cosine to 1e-6, gradient norm clipped at 1),
# pose loss (beta 10) +
# flow end-point error on the whole pyramid + inverse-depth L1, 10 % zero-motion pairs,
# validation on 500 fixed test pairs every 400 steps, last.ckpt every 200 steps.
#
# How it was chosen: `python diagnose.py` (estimator contraction on held-out VSSD views) of
# 600-step probes, 2026-12-15, 2-core machine — translation error ratio at 5 / 50 / 200 mm,
# gain at 50 mm, rotation ratio at 0.25 / 2 deg (ratio 1 = "no motion"):
#   flownetc_small (the former preset), handheld data   1.09 / 0.97 / 0.98, gain 0.04; 1.17 / 0.43
#   + rigid LS head                                      3.46 / 0.82 / 0.84, gain 0.26; 1.39 / 0.47
#   + rigid LS head + 1/4 matching (fine_displacement 3) 4.42 / 0.76 / 0.72, gain 0.42; 1.76 / 0.46
#   the same on servo-only data                          1.98 / 0.92 / 0.93, gain 0.13; 1.01 / 0.64
#   the same on mixed data                               3.30 / 0.74 / 0.77, gain 0.37; 1.59 / 0.47
#   the same + symmetric inference (both directions)     0.85 / 0.73 / 0.72, gain 0.32; 0.64 / 0.34
# Relit frames (the pipeline renders with render.relight_fraction=0.3), 600-step probes, 2026-12-16:
# under changed light the p90 ratios at 5 / 20 mm fell from 14.8 / 3.1 to 5.0 / 2.0, same-light
# rows unchanged (docs/history.md, rounds 1–2; the full tables: git show d1ffe65:docs/model.md).
# Time per step and per run: docs/performance.md.
# - max_minutes: a safety net (clean stop, last.ckpt, metrics.json status "time_limit"), not the
#   schedule: 45 min lets the 1,200 steps finish on a machine about 3x slower than the 2-core one
#   (docs/performance.md); a run that does hit it says so in its log, in metrics.json and in the
#   benchmark report ("Warning: the CNN below is not the preset's network"). Raise it (or null)
#   with more steps (the pipeline: params.yaml train.max_minutes).
data:
  image_size: [96, 128]
  batch_size: 32
  num_workers: 1
  val_pairs: 500
  return_depth: true   # labels of the flow and inverse-depth losses (model.flow_weight, depth_weight)
  zero_motion_fraction: 0.1   # "same view -> zero motion", the end of every servo run
  # on 2 CPU cores the loader worker has idle time and the training process has none: jitter there
  # (jitter_on=batch, the data configs' default, is for a GPU: ~70 ms per batch of 32 on this CPU)
  jitter_on: loader

optim:
  lr: 1.0e-3

trainer:
  max_steps: 1200
  gradient_clip_val: 1.0   # a probe with loss.beta=1 diverged at step 170 (flow error 0.6 -> 456 px): clip spikes
  val_check_interval: 400
  log_every_n_steps: 20

callbacks:
  last_checkpoint:
    every_n_train_steps: 200

# two torch threads beside the loader worker: 15-25 % faster per step than one on the 2-core
# machine (benchmarks/bench_train_step.py: the worker uses ~20 % of a core, so the second thread
# gets most of it; docs/performance.md). On a machine busy with other work, threads=1 is safer:
# OpenMP threads that share a core with another process spin.
threads: 2
max_minutes: 45
