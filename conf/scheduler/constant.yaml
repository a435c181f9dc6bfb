# Constant LR (optim.lr throughout).
_target_: torch.optim.lr_scheduler.ConstantLR
_partial_: true
factor: 1.0
total_iters: 0
interval: step
frequency: 1
