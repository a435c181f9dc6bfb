# DFVS-style flow IBVS: dense DIS optical flow (current → desired) as the feature error,
# point interaction matrices with the current depth and intrinsics, LM-style law.
_target_: vs_lightning.servo.classical.flow_ibvs.FlowIBVSController
name: flow_ibvs
flow: dis
stride: 2
gain: 0.3
mu: 0.01
stop_flow_px: 0.3
