# <run_dir>/csv/version_N/{metrics.csv,hparams.yaml}
csv:
  _target_: lightning.pytorch.loggers.CSVLogger
  save_dir: ${paths.output_dir}
  name: csv
  prefix: ""
