# Checkpoints in <run_dir>/checkpoints/:
#   best.ckpt  lowest val/pose_err (median trans. error cm + median rot. error deg), at validation
#   last.ckpt  every `every_n_train_steps` steps and at the end: a kill loses at most that
#              many steps; `ckpt_path=last` resumes (step, optimiser, LR schedule).
# Both never overwrite a file with non-finite weights (SafeModelCheckpoint).
model_checkpoint:
  _target_: vs_lightning.models.callbacks.SafeModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best
  monitor: val/pose_err
  mode: min
  save_top_k: 1
  save_last: false
  auto_insert_metric_name: false
  enable_version_counter: false
  save_on_train_epoch_end: false
  verbose: false
last_checkpoint:
  _target_: vs_lightning.models.callbacks.SafeModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  save_top_k: 0
  save_last: true
  every_n_train_steps: 250
  enable_version_counter: false
  save_on_train_epoch_end: false
# A NaN/inf loss or gradient stops training with a message naming the step.
# action: raise (error, non-zero exit) | stop (log it, end the run, let a sweep go on)
finite_loss:
  _target_: vs_lightning.models.callbacks.FiniteLossGuard
  action: raise
  check_grads: true
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
# progress bar with train/loss, val/pose_err and it/s
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
