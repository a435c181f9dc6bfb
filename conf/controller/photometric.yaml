# Direct photometric visual servoing (Collewet & Marchand 2011): grey levels as features,
# luminance interaction matrix from the desired image's gradients and depth, LM-style law,
# coarse-to-fine (half, then full resolution).
_target_: vs_lightning.servo.classical.photometric.PhotometricController
name: photometric
gain: 0.5
mu: 0.01
stop_mse: 0.5
