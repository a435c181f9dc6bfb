# Kendall & Cipolla 2017 homoscedastic weighting:
#   L = D_t exp(-s_x) + s_x + D_q exp(-s_q) + s_q,   s_x, s_q learnable.
# beta (optional) starts the weighting at a fixed-beta balance: s_q = s_x - ln(beta).
_target_: vs_lightning.models.losses.LearnedPoseLoss
s_x_init: 0.0
s_q_init: -3.0
beta: null
translation_unit: m
norm: l2
sign_invariant: true
