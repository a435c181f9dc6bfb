# One GPU, bf16 autocast (weights and the loss stay fp32).
defaults:
  - cpu
  - _self_
accelerator: gpu
devices: 1
precision: bf16-mixed
benchmark: true
