# Training config (lightning-hydra-template layout). `python train.py` == the CPU preset
# (experiment=cpu): synthetic pairs, flownetc_rigid, CPU trainer, CSV logger.
#
#   python train.py                                   # CPU preset (time: docs/performance.md)
#   python train.py experiment=paper data.root=/data/7scenes   # the paper on a GPU
#   python train.py model=flownet loss.beta=5e5       # any group/value from the CLI
#   python train.py ckpt_path=last hydra.run.dir=outputs/runs/train/RUN   # resume a run in place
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

hydra:
  help:
    app_name: train.py
    template: |-
      train.py: train the pose network (PyTorch Lightning): image pairs in, the relative camera
      pose T_c_cs out. The default is the CPU preset (experiment=cpu) on the synthetic renders,
      which a fresh clone renders first. docs/training.md.

      Usage: python train.py [key=value ...]    sweeps: python train.py -m key=a,b ...

      Main options
        experiment=cpu            cpu (the default, make demo's) | cpu_long (the shipped model's) |
                                  paper (the paper's setting: 7-Scenes, 512x384, on a GPU)
        model=flownetc_rigid      flownetc_rigid | flownetc_small | flownet_small | flownet | resnet18
        data=synthetic            synthetic | sevenscenes; data.root=DIR data.batch_size=N
                                  data.image_size=[H,W] data.num_workers=N data.frame_cache=DIR
        loss=posenet              posenet | learned; loss.beta=B loss.translation_unit=m|mm
                                  loss.norm=l2|squared (loss.beta=5e5 with mm and squared: the paper)
        optim=adam optim.lr=LR    scheduler=cosine | step | onecycle | constant
        trainer=cpu               cpu | gpu | ddp; trainer.max_steps=N trainer.devices=N
        logger=csv                csv | wandb (logger.wandb.offline=false to sync) | none
        seed=42  threads=N  max_minutes=M (a wall-clock cap; null: none)
        ckpt_path=last            resume the run directory's last.ckpt (or a checkpoint file)
        init_weights=FILE         start the network from a checkpoint or shipped (a warm restart)
        hydra.run.dir=DIR         the run directory; default outputs/runs/train/TIME

      Writes into the run directory: checkpoints/best.ckpt and last.ckpt, csv/metrics.csv,
      metrics.json, config.yaml.
      The composed config: --cfg job.  Hydra's own flags: --hydra-help.
