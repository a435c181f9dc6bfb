# L = D(s*t_hat, s*t) + beta * min_{+-q} D(q_hat, q/|q|); D = |.| (l2) or 1/2|.|^2 (squared,
# Caffe EuclideanLoss); s = 1 (m) or 1000 (mm).
# The paper: translation_unit=mm norm=squared beta=5e5 (experiment=paper sets these).
# CPU default: metres + plain L2 with beta=1 — a 1 cm error costs 0.01 and a 1 deg error
# ~0.0087, so both terms weigh alike (the same balance the paper's 5e5 strikes in mm^2).
_target_: vs_lightning.models.losses.PoseNetLoss
beta: 1.0
translation_unit: m
norm: l2
sign_invariant: true
