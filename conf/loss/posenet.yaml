# L = D(s*t_hat, s*t) + beta * min_{+-q} D(q_hat, q/|q|); D = |.| (l2) or 1/2|.|^2 (squared,
# Caffe EuclideanLoss); s = 1 (m) or 1000 (mm).
# The paper: translation_unit=mm norm=squared beta=5e5 (experiment=paper sets these).
# CPU default: metres + plain L2, beta = 10. With plain norms each term's gradient is a
# unit vector, so beta is the rotation:translation gradient ratio. On the synthetic data
# (median motion 8.8 cm, 4.7 deg) beta = 1 (errors weighed 1 cm ~ 1 deg) learned nothing
# in 300 steps from scratch, while beta = 10 (and no dropout) started to cut the rotation
# error by step 300 (4.65 -> 4.2 deg); rotation — a near-global image shift — is what the
# network picks up first and what PBVS needs most.
_target_: vs_lightning.models.losses.PoseNetLoss
beta: 10.0
translation_unit: m
norm: l2
sign_invariant: true
