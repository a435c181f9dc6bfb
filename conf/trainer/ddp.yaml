# Multi-GPU / multi-node DDP: trainer.devices=N trainer.num_nodes=M. data.batch_size is
# per rank (global batch = batch_size * devices * num_nodes). For a CPU smoke test:
#   trainer=ddp trainer.accelerator=cpu trainer.strategy=ddp_spawn trainer.devices=2 trainer.precision=32-true
defaults:
  - gpu
  - _self_
strategy: ddp
devices: 4
num_nodes: 1
sync_batchnorm: false
use_distributed_sampler: true
