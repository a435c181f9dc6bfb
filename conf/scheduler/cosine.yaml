# Cosine decay to eta_min over the whole run (T_max: null = total optimiser steps).
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
T_max: null
eta_min: 1.0e-6
interval: step
frequency: 1
