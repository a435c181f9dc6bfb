# @package _global_
# CPU preset — the default (`python train.py`): the synthetic renders at their native
# 128x96, flownet_small (width 0.25), batch 32, 1,600 Adam steps (lr 1e-3, cosine to 1e-6),
# validation on 1,000 fixed test pairs every 400 steps, last.ckpt every 200 steps.
#
# Sizing, measured on the 2-core machines (benchmarks/bench_model.py, /tmp runs of train.py):
# - resolution: 128x96 is what data/synthetic holds (no resize); 512x384 costs ~16x.
# - width 0.25: 8-11 ms per inference pair, 3.2M params; width 0.5 is ~2.3x slower per
#   step, width 1 ~14x.
# - batch 32, model only: 0.26 s/step with 2 free threads (~125 pairs/s), 0.49 s/step
#   with 1 thread; the loader adds ~4 ms per pair (PNG decode + jitter) in one worker.
# - threads 1 + 1 loader worker: measured 0.55 s/step end to end (1,600 steps ~ 15 min).
#   Two torch threads beside the worker or any other load make OpenMP spin: 1.4-3.6 s/step
#   at load ~4 (vs 0.55). On an idle machine `threads=2` measured 0.39 s/step (~10 min).
# - steps: 1,600 x 0.55 s ~ 15 min (51k pairs ~ half an epoch of ~105k pairs).
#   From scratch this is short: in a 2,770-step run (25 min) the validation rotation
#   error fell 4.65 -> 3.1 deg (median; zero-motion predictor 4.65) and translation stayed
#   at ~8.9 cm (zero predictor 8.8). More steps help (`trainer.max_steps=6000`, as the DVC
#   pipeline's params.yaml sets); see the report on what this means for servoing.
# - lr 1e-3 (not the paper's 1e-4, which is tuned for 75k steps from FlowNet weights);
#   cosine decays it to 1e-6 over the run.
# - max_minutes: a safety net (clean stop, last.ckpt, metrics.json status "time_limit"),
#   not the schedule; raise it (or null) with a larger trainer.max_steps.
data:
  image_size: [96, 128]
  batch_size: 32
  num_workers: 1
  val_pairs: 1000
  return_depth: true   # for the flow supervision of flownet_small (model.flow_weight)

optim:
  lr: 1.0e-3

trainer:
  max_steps: 1600
  val_check_interval: 400
  log_every_n_steps: 20

callbacks:
  last_checkpoint:
    every_n_train_steps: 200

threads: 1
max_minutes: 25
