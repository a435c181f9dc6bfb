# Hydra's own settings. Run dir: outputs/runs/<task>/<time>; multirun: outputs/multiruns/<task>/<time>/<job>.
# Hydra saves the composed config in <run_dir>/.hydra/ (config.yaml, overrides.yaml);
# train() also writes the *resolved* config to <run_dir>/config.yaml.
run:
  dir: ${paths.log_dir}/runs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/multiruns/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
job_logging:
  handlers:
    file:
      filename: ${hydra.runtime.output_dir}/${task_name}.log
