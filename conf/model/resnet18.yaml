# torchvision ResNet-18 (random init, never downloads weights) with a 6-channel stem
# and the same pose head. model.pretrained does not apply.
_target_: vs_lightning.models.resnet.ResNet18Pose
image_size: ${data.image_size}
fc_dim: 512
dropout: 0.3
pretrained: null
