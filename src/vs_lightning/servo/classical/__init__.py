"""The classical peers of the benchmark, one file each — its feature and its task settings, behind
:class:`~vs_lightning.servo.controllers.Controller`: :mod:`.pnp` (keypoints + PnP → PBVS),
:mod:`.photometric` (luminance servoing, its interaction matrix in :mod:`.interaction`),
:mod:`.flow_ibvs` (dense flow points → IBVS)."""
