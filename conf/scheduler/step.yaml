# The paper: halve the LR every 30,000 iterations (of 75,000). step_size is in optimiser
# steps (interval: step); a value in (0, 1) is a fraction of the run's total steps:
# 0.4 x 75,000 = 30,000 in experiment=paper, and the same shape for shorter runs.
# An int (scheduler.step_size=30000) is used as is.
_target_: torch.optim.lr_scheduler.StepLR
_partial_: true
step_size: 0.4
gamma: 0.5
interval: step
frequency: 1
