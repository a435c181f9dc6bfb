# <run_dir>/csv/{metrics.csv,hparams.yaml}: the training curves (step = trainer.global_step;
# train/loss, lr, train/flow_epe, val/*), read by the report and `dvc plots`. A fixed folder
# (no version_N): a resumed run (ckpt_path=last) keeps the rows up to its checkpoint's step.
csv:
  _target_: lightning.pytorch.loggers.CSVLogger
  save_dir: ${paths.output_dir}
  name: ""
  version: csv
  prefix: ""
