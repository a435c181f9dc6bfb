# flownetc_small's backbone (FlowNetC at width 0.25, soft-argmax matching prior) with a head that
# has the geometry built in: a small convolutional head predicts inverse depth and a confidence
# on the 1/4 grid, and the pose is the weighted least-squares rigid motion of the predicted flow
# (the interaction-matrix equation f = L(x, ρ) ξ, Gauss-Newton refined), with a learnable focal
# length. The network still sees only the two images; depth and intrinsics are training labels.
# See src/vs_lightning/models/rigid.py.
_target_: vs_lightning.models.rigid.FlowNetCRigidPose
width: 0.25
image_size: ${data.image_size}
batch_norm: false
max_displacement: 4   # 1/8-resolution cells: ±32 px at 128x96
soft_argmax: true
fine_displacement: 2  # second matching stage at 1/4 after warping, ±2 cells (±8 px at 128x96)
fovy_deg: 60.0        # initial value of the learnable focal length
head_channels: 32
gn_iterations: 2
damping: 1.0e-3
init_inverse_depth: 0.5
symmetric: true       # inference averages (current, desired) with the inverse of (desired, current)
input_norm: none      # none | lcn: local contrast normalisation of each channel (a light's gain and shading cancel)
lcn_sigma_px: 4.0     # lcn's Gaussian, input pixels
lcn_eps: 0.01         # lcn's contrast floor, in [0, 1] image units (blank regions stay quiet)
# Auxiliary losses (need data.return_depth=true): flow end-point error on the pyramid (as
# flownetc_small) and L1 on the predicted inverse depth (1/m) against the rendered depth.
flow_weight: 1.0
flow_scale_weights: [1.0, 1.0, 1.0, 1.0, 1.0]
depth_weight: 1.0
pretrained: null
