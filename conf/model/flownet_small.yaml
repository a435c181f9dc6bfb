# FlowNetS at a quarter of the paper's channels for the CPU preset (same layers, same
# 2-channel flow map into the head; 3.2M parameters at 128x96). Dropout 0: with a short,
# from-scratch schedule, dropout 0.3 delayed learning (see conf/loss/posenet.yaml).
_target_: vs_lightning.models.flownet.FlowNetSPose
width: 0.25
image_size: ${data.image_size}
fc_dim: 512
batch_norm: false
dropout: 0.0
pretrained: null   # width != 1: a FlowNetS checkpoint only reports shape mismatches
