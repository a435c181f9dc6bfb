# Keypoint matches + desired depth and intrinsics → PnP-RANSAC → the same PBVS law as cnn.
# SIFT by default (at 160×120 ORB finds too few correct matches); detector=orb|akaze|sift.
_target_: vs_lightning.servo.classical.pnp.PnPController
name: pnp
detector: sift
n_features: 1000
upsample: 1.5
ratio: 0.8
min_inliers: 8
ransac_px: 1.5
gain: 0.3
