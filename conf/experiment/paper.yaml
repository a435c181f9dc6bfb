# @package _global_
# Saxena et al. (ICRA 2017) as published: 7-Scenes train split (pairs <= 10 frames apart),
# 512x384 input, FlowNetS at full width (optionally from FlowNet weights:
# model.pretrained=/path/flownets_EPE1.951.pth.tar), PoseNet loss in mm with squared
# norms and beta = 5e5, Adam 1e-4 (0.9, 0.99) halved every 30,000 iterations, batch 40,
# 75,000 iterations, one GPU (bf16 autocast).
#   python train.py experiment=paper data.root=/data/7scenes
defaults:
  - override /data: sevenscenes
  - override /model: flownet
  - override /loss: posenet
  - override /optim: adam
  - override /scheduler: step
  - override /trainer: gpu

data:
  image_size: [384, 512]
  batch_size: 40

loss:
  translation_unit: mm
  norm: squared
  beta: 5.0e5

trainer:
  max_steps: 75000
  val_check_interval: 2500
  log_every_n_steps: 50

callbacks:
  last_checkpoint:
    every_n_train_steps: 2500
