# Lightning Trainer on the CPU (fp32). Step-based: max_steps, validation every
# val_check_interval optimiser steps (check_val_every_n_epoch: null).
_target_: lightning.pytorch.trainer.Trainer
default_root_dir: ${paths.output_dir}
accelerator: cpu
devices: 1
precision: 32-true
max_steps: 3000
max_epochs: -1
val_check_interval: 500
check_val_every_n_epoch: null
limit_val_batches: null
num_sanity_val_steps: 1
log_every_n_steps: 20
gradient_clip_val: null     # e.g. 1.0 to clip the global grad norm
gradient_clip_algorithm: norm
accumulate_grad_batches: 1
deterministic: false
benchmark: false
enable_progress_bar: true
enable_model_summary: true
fast_dev_run: false
