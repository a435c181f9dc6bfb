# Training config (lightning-hydra-template layout). `python train.py` == the CPU preset
# (experiment=cpu): synthetic pairs, flownetc_rigid, CPU trainer, CSV logger.
#
#   python train.py                                   # CPU preset, ~13 min on 2 cores
#   python train.py experiment=paper data.root=/data/7scenes   # the paper on a GPU
#   python train.py model=flownet loss.beta=5e5       # any group/value from the CLI
#   python train.py ckpt_path=last hydra.run.dir=outputs/train # resume a run in place
#   python train.py -m loss.beta=1e4,1e5,5e5 model=flownet_small,resnet18 scheduler=step,cosine
#
# Multirun on a SLURM cluster (optional extra: `pip install -e .[slurm]`, i.e.
# hydra-submitit-launcher; not needed otherwise):
#   python train.py -m hydra/launcher=submitit_slurm hydra.launcher.partition=gpu \
#     hydra.launcher.gpus_per_node=1 hydra.launcher.timeout_min=720 \
#     experiment=paper loss.beta=1e5,5e5
# Each run of a sweep writes <sweep_dir>/<job_num>/{config.yaml,metrics.json,checkpoints/}.

defaults:
  - _self_
  - paths: default
  - data: synthetic
  - model: flownetc_rigid
  - loss: posenet
  - optim: adam
  - scheduler: cosine
  - trainer: cpu
  - logger: csv
  - callbacks: default
  - hydra: default
  - experiment: cpu

task_name: train
seed: 42
# null: fresh run; "last": resume <run_dir>/checkpoints/last.ckpt if it exists
# (starts fresh otherwise); or a path to any checkpoint of this config.
ckpt_path: null
# null, or a checkpoint of the same network (a .ckpt, a released .pt, or "shipped") whose weights
# start this run; optimiser, schedule and step count start fresh (a warm restart / fine-tune)
init_weights: null
# torch intra-op threads (torch.set_num_threads); null: torch's default (one per core)
threads: null
# wall-clock cap in minutes (Lightning's max_time; training stops and checkpoints); null: none
max_minutes: null
# metric returned to Hydra sweepers (e.g. Optuna) and copied into metrics.json
optimized_metric: val/pose_err
# true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
debug: false
