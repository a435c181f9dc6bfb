# FlowNetS at a quarter of the paper's channels for the CPU preset (same layers, same
# 2-channel flow map into the head; 3.2M parameters at 128x96). Dropout 0: with a short,
# from-scratch schedule, dropout 0.3 delayed learning (see conf/loss/posenet.yaml).
_target_: vs_lightning.models.flownet.FlowNetSPose
width: 0.25
image_size: ${data.image_size}
fc_dim: 512
batch_norm: false
dropout: 0.0
# Auxiliary loss on the 2-channel map: end-point error against the ground-truth rigid flow
# computed from the current depth, K and T_c_cs (needs data.return_depth=true). The paper's
# map is a flow map because its FlowNetS starts from FlowNet weights; from scratch on the CPU
# the pose loss alone left the map (and the pose) unlearned — with this, translation error
# fell below the "no motion" score within 200 steps (9.5 vs 10.6 cm median).
flow_weight: 1.0
pretrained: null   # width != 1: a FlowNetS checkpoint only reports shape mismatches
