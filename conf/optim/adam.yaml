# The paper: Adam, lr 1e-4, betas (0.9, 0.99). `params` is supplied by the module.
_target_: torch.optim.Adam
_partial_: true
lr: 1.0e-4
betas: [0.9, 0.99]
weight_decay: 0.0
