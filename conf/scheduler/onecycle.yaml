# One-cycle (warm-up then anneal); total_steps: null = total optimiser steps.
_target_: torch.optim.lr_scheduler.OneCycleLR
_partial_: true
max_lr: ${optim.lr}
total_steps: null
pct_start: 0.1
anneal_strategy: cos
div_factor: 10.0
final_div_factor: 100.0
cycle_momentum: false
interval: step
frequency: 1
