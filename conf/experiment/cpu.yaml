# @package _global_
# CPU preset — the default (`python train.py`): the synthetic renders at their native
# 128x96, flownet_small (width 0.25), batch 32, 3,000 Adam steps (lr 1e-3, cosine to 1e-6),
# validation on 1,000 fixed test pairs every 500 steps, last.ckpt every 250 steps.
#
# Sizing (2 shared cores; measured here, see benchmarks/bench_model.py):
# - resolution: 128x96 is what data/synthetic holds (no resize); 512x384 costs ~16x.
# - width 0.25: ~8 ms per inference pair (2 threads), 3.2M params; width 0.5 is ~2.3x
#   slower per step for little gain in 300-step probes, width 1 ~14x.
# - batch 32 at width 0.25: ~0.26 s per optimiser step (model only, 2 free threads,
#   ~125 pairs/s); the data loader (PNG decode + jitter) adds ~4 ms per pair, so one
#   loader worker (num_workers: 1) runs beside ONE torch thread (threads: 1): with two
#   threads plus a worker on two cores (or any other load) OpenMP threads spin and a
#   step took 1.4-2.1 s instead of 0.55 s (measured at load ~4).
# - 3,000 steps x ~0.25-0.3 s = 12-15 min, ~96k pairs ~ 0.9 epoch of the ~105k pairs.
# - lr 1e-3 (not the paper's 1e-4, which is tuned for 75k steps from FlowNet weights):
#   from scratch the short run needs the larger step; cosine decays it to 1e-6.
# - max_minutes: 25 stops a run on a slow/overloaded machine cleanly (checkpoint +
#   metrics.json), a safety net, not the schedule.
data:
  image_size: [96, 128]
  batch_size: 32
  num_workers: 1
  val_pairs: 1000

optim:
  lr: 1.0e-3

trainer:
  max_steps: 3000
  val_check_interval: 500
  log_every_n_steps: 20

callbacks:
  last_checkpoint:
    every_n_train_steps: 250

threads: 1
max_minutes: 25
