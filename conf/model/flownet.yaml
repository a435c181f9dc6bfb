# FlowNetS + pose head (Saxena et al. 2017), module names as the public FlowNetS
# PyTorch port. width 1.0 = the paper's channels (38.7M conv params); the FC input
# size (2 x H/4 x W/4 flow map) follows data.image_size.
_target_: vs_lightning.models.flownet.FlowNetSPose
width: 1.0
image_size: ${data.image_size}
fc_dim: 1024
# true: FlowNetS-BN of the port (BatchNorm after each encoder conv); false = the paper
batch_norm: false
dropout: 0.5
# path to a FlowNetS checkpoint in the PyTorch-port layout ({"state_dict": {"conv1.0.weight", ...}});
# loaded into the encoder/decoder before training (keys/shapes reported). null: random init.
pretrained: null
# auxiliary end-point-error loss on the 2-channel map against the rendered rigid flow (needs
# data.return_depth=true, as flownet_small); 0: the paper's pose loss alone (it starts from
# FlowNet weights, model.pretrained)
flow_weight: 0.0
