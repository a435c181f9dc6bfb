# Where things live. root_dir is the repo root (the CWD unless VS_LIGHTNING_ROOT is set);
# output_dir is Hydra's run dir (outputs/runs/train/<time> by default, or hydra.run.dir).
root_dir: ${oc.env:VS_LIGHTNING_ROOT,.}
data_dir: ${paths.root_dir}/data
log_dir: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
