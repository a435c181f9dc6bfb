# @package _global_
# CPU preset (the default: `python train.py`). Placeholder; sized below.
data:
  image_size: [96, 128]
  batch_size: 32
  num_workers: 1
trainer:
  max_steps: 3000
  val_check_interval: 500
max_minutes: 20
