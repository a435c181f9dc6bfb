# Weights & Biases via Lightning's WandbLogger. Offline by default (files in
# <run_dir>/wandb; `wandb sync <run_dir>/wandb/offline-run-*` later); logger.wandb.offline=false
# to sync live (needs `wandb login`). Combine with CSV: 'logger=[csv,wandb]'.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: vs_lightning
  name: ${task_name}
  save_dir: ${paths.output_dir}
  dir: ${paths.output_dir}
  offline: true
  log_model: false
  group: ""
  tags: []
  job_type: train
