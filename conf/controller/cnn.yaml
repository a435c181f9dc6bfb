# The paper's controller: PBVS driven by the network's T_c_cs (images only).
_target_: vs_lightning.servo.controllers.CNNController
name: cnn
# auto: the checkpoint `dvc repro` trains (pipeline_ckpt) when it exists, else the model shipped in
# vs_lightning/weights (cpu_long; MODEL_CARD.md); shipped: always that one; or any .ckpt path
ckpt: auto
pipeline_ckpt: ${paths.root_dir}/outputs/train/checkpoints/best.ckpt
gain: 0.25
# onnx: ONNX Runtime, desired image encoded once per episode (fast); torch: the eager network (any device)
backend: onnx
device: cpu
stop_translation_m: 0.004
stop_rotation_deg: 0.3
stop_patience: 3
max_step_m: 0.05
max_step_deg: 5.0
threads: 1
