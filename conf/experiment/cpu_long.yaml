# @package _global_
# The shipped model's preset (vs_lightning/weights/cpu_long.pt, MODEL_CARD.md beside it):
# experiment=cpu with a longer schedule (its time: MODEL_CARD.md), resumable.
#
#   python train.py experiment=cpu_long data.root=data/synthetic hydra.run.dir=outputs/cpu_long
#   python train.py experiment=cpu_long data.root=data/synthetic hydra.run.dir=outputs/cpu_long ckpt_path=last  # after a kill
#   python -m vs_lightning.models.release ckpt=outputs/cpu_long/checkpoints/last.ckpt
defaults:
  - cpu

trainer:
  max_steps: 5000
  val_check_interval: 1000

callbacks:
  last_checkpoint:
    every_n_train_steps: 250

max_minutes: 110
