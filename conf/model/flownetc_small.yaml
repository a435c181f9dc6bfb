# The CPU preset's network: FlowNetC at a quarter of the paper's channels — conv1-conv3 shared
# by the two images, a correlation layer at 1/8 over ±max_displacement cells, then FlowNetS's
# conv3_1 … decoder — with the same 2-channel 1/4-resolution map and the same pose head as
# flownet_small (the paper's FlowNetS). soft_argmax: the correlation is a cosine similarity
# whose soft-argmax is a flow prior that flow3/flow2 refine, so matching works from step 0.
# From scratch on the CPU the stacked-input FlowNetS did not learn flow in the budget (flow
# error = that of a zero map); this does (see conf/experiment/cpu.yaml for the probes).
_target_: vs_lightning.models.flownet.FlowNetCPose
width: 0.25
image_size: ${data.image_size}
fc_dim: 512
batch_norm: false
dropout: 0.0
max_displacement: 4   # 1/8-resolution cells: ±32 px at 128x96
soft_argmax: true
# Auxiliary end-point-error loss on the flow pyramid against the ground-truth rigid flow from
# the current depth, K and T_c_cs (needs data.return_depth=true); weights for
# [flow2, flow3, flow4, flow5, flow6], each level's error in its own pixels.
flow_weight: 1.0
flow_scale_weights: [1.0, 1.0, 1.0, 1.0, 1.0]
pretrained: null   # no public FlowNetC checkpoint at width 0.25: train from scratch
