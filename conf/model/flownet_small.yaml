# FlowNetS at a quarter of the paper's channels for the CPU preset (same layers, same
# 2-channel flow map into the head). At 128x96, 2 threads: ~8 ms per inference pair,
# ~0.25 s per training step of 32 pairs (see experiment/cpu.yaml).
_target_: vs_lightning.models.flownet.FlowNetSPose
width: 0.25
image_size: ${data.image_size}
fc_dim: 512
batch_norm: false
dropout: 0.3
pretrained: null   # width != 1: a FlowNetS checkpoint only reports shape mismatches
