# The contraction loss (docs/model.md): each pair's pose error relative to its own motion — the
# contraction diagnostic's ratio, which decides whether PBVS shrinks the error at that size —
# plus the PoseNet term of the CPU preset (metres, L2, beta 10) for the large motions.
_target_: vs_lightning.models.losses.ContractionLoss
eps_t_m: 0.005        # ratio floor for translation (zero-motion pairs: estimate pulled to 0 at 1/eps)
eps_r_deg: 0.25       # ratio floor for rotation
rotation_weight: 1.0
absolute_weight: 1.0  # the PoseNet term's weight (0: ratios only)
beta: 10.0
