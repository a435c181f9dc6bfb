# @package _global_
# CPU preset — the default (`python train.py`): the synthetic renders at their native
# 128x96, flownetc_small (FlowNetC at width 0.25 with a soft-argmax matching prior; the
# paper's FlowNetS is `model=flownet_small`), batch 32, 1,400 Adam steps (lr 1e-3, cosine to
# 1e-6), pose loss + flow end-point-error loss on the whole flow pyramid, validation on 1,000
# fixed test pairs every 400 steps, last.ckpt every 200 steps.
#
# Why this model (400/800-step probes, 300 validation pairs, 2026-12-13, 2-core machine;
# "no motion" scores 9.7 cm / 5.7 deg there, a zero flow map 2.3 px end-point error):
# - flownet_small (stacked input) with the flow loss on flow2 only, on all five levels, with
#   BatchNorm, or with lr 3e-3: flow EPE 2.20-2.23 px after 400 steps = the zero-flow
#   error, 9.6-10.0 cm, 4.5-5.6 deg. FlowNetC with a plain correlation: the same (2.22 px).
# - flownetc_small with the soft-argmax prior: 1.13 px / 9.5 cm / 2.6 deg at 400 steps,
#   0.92 px / 9.0 cm / 2.4 deg at 800. A second matching stage at 1/4 (coarse to fine) was
#   worse (1.03 px / 9.5 cm at 800) and slower, and was dropped.
# - With ground-truth flow as its input, the paper's head reaches 5.6 cm / 1.1 deg in the same
#   800 x 32 pairs (benchmarks/diag_gt_flow_head.py): translation is limited by the learned flow.
# Cost: ~0.65 s/step with threads 1 + 1 loader worker (FlowNetS: ~0.5 s/step), so 1,400
# steps ~ 15 min. Two torch threads beside the worker make OpenMP spin under any other load.
# - max_minutes: a safety net (clean stop, last.ckpt, metrics.json status "time_limit"),
#   not the schedule; raise it (or null) with a larger trainer.max_steps.
data:
  image_size: [96, 128]
  batch_size: 32
  num_workers: 1
  val_pairs: 1000
  return_depth: true   # for the flow supervision (model.flow_weight)

optim:
  lr: 1.0e-3

trainer:
  max_steps: 1400
  val_check_interval: 400
  log_every_n_steps: 20

callbacks:
  last_checkpoint:
    every_n_train_steps: 200

threads: 1
max_minutes: 25
