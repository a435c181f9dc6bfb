"""Pose regression losses (inputs: raw prediction and target poses, ``(B, 7)``
``[t (m), q wxyz]``; translation is in metres everywhere outside the loss).

``PoseNetLoss`` (Kendall et al. 2015, used by Saxena et al. 2017)::

    L = D(s·x̂, s·x) + β · min(D(q̂, q/‖q‖), D(q̂, −q/‖q‖))

with ``s = 1`` (``translation_unit="m"``) or ``1000`` (``"mm"``) and
``D(a, b) = ‖a − b‖`` (``norm="l2"``) or ``½‖a − b‖²`` (``norm="squared"``: Caffe's
EuclideanLoss). The paper's setting is ``mm`` + ``squared`` + ``β = 5e5``: a 50 mm
error gives ½·50² = 1,250 and a 0.07 quaternion error 5e5·½·0.07² ≈ 1,225.

The predicted quaternion is *not* normalised inside the loss (as in the paper):
the target is unit so the prediction is pulled onto the unit sphere anyway, and
normalising would put a 1/‖q̂‖ singularity into the gradient. It is normalised at
inference (:func:`vs_lightning.models.head.normalize_pose`). ``q`` and ``−q`` are
the same rotation, so the rotation term takes the nearer of the two.

``LearnedPoseLoss`` (Kendall & Cipolla 2017, homoscedastic uncertainty)::

    L = D_x · exp(−s_x) + s_x + D_q · exp(−s_q) + s_q

with learnable ``s_x``, ``s_q`` (initialised 0 and −3, or ``s_q = s_x − ln β`` when
``beta`` is given, i.e. starting at the fixed-β balance).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from vs_lightning.camera import backproject_pixels, project_points

__all__ = ["PoseNetLoss", "LearnedPoseLoss", "pose_loss_terms", "rigid_flow", "flow_epe",
           "coarse_inverse_depth"]

_UNITS = {"m": 1.0, "mm": 1000.0}
_NORMS = ("l2", "squared")


def _check(translation_unit: str, norm: str) -> float:
    if translation_unit not in _UNITS:
        from vs_lightning.errors import VSLightningError

        raise VSLightningError(
            f"loss.translation_unit={translation_unit!r}: expected one of {sorted(_UNITS)}"
        )
    if norm not in _NORMS:
        from vs_lightning.errors import VSLightningError

        raise VSLightningError(f"loss.norm={norm!r}: expected one of {list(_NORMS)}")
    return _UNITS[translation_unit]


def _dist(diff: torch.Tensor, norm: str) -> torch.Tensor:
    sq = (diff * diff).sum(dim=-1)
    if norm == "squared":
        return 0.5 * sq
    # plain L2 norm; the eps keeps the gradient finite at exactly zero error
    return torch.sqrt(sq + 1e-12)


def pose_loss_terms(
    pred: torch.Tensor,
    target: torch.Tensor,
    translation_unit: str = "m",
    norm: str = "l2",
    sign_invariant: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample translation and rotation terms ``(B,), (B,)`` before weighting."""
    scale = _check(translation_unit, norm)
    t_hat, q_hat = pred[..., :3], pred[..., 3:7]
    t, q = target[..., :3], target[..., 3:7]
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    lt = _dist((t_hat - t) * scale, norm)
    lq = _dist(q_hat - q, norm)
    if sign_invariant:
        lq = torch.minimum(lq, _dist(q_hat + q, norm))
    return lt, lq


class PoseNetLoss(nn.Module):
    """``forward(pred, target) -> dict(loss, loss_t, loss_q)`` (batch means)."""

    def __init__(
        self,
        beta: float = 1.0,
        translation_unit: str = "m",
        norm: str = "l2",
        sign_invariant: bool = True,
    ) -> None:
        super().__init__()
        _check(translation_unit, norm)
        self.beta = float(beta)
        self.translation_unit = translation_unit
        self.norm = norm
        self.sign_invariant = bool(sign_invariant)

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
        lt, lq = pose_loss_terms(pred, target, self.translation_unit, self.norm, self.sign_invariant)
        lt, lq = lt.mean(), lq.mean()
        return {"loss": lt + self.beta * lq, "loss_t": lt, "loss_q": lq}

    def extra_repr(self) -> str:
        return f"beta={self.beta:g}, translation_unit={self.translation_unit}, norm={self.norm}"


class LearnedPoseLoss(nn.Module):
    """Homoscedastic-uncertainty weighting with learnable ``s_x`` and ``s_q``.

    ``forward`` returns ``loss``, ``loss_t``, ``loss_q`` and the current ``s_x``,
    ``s_q`` (the effective β is ``exp(s_x − s_q)``).
    """

    def __init__(
        self,
        s_x_init: float = 0.0,
        s_q_init: float = -3.0,
        beta: float | None = None,
        translation_unit: str = "m",
        norm: str = "l2",
        sign_invariant: bool = True,
    ) -> None:
        super().__init__()
        _check(translation_unit, norm)
        if beta is not None:
            if not beta > 0:
                from vs_lightning.errors import VSLightningError

                raise VSLightningError(f"loss.beta={beta}: expected a positive number or null")
            s_q_init = s_x_init - math.log(beta)
        self.s_x = nn.Parameter(torch.tensor(float(s_x_init)))
        self.s_q = nn.Parameter(torch.tensor(float(s_q_init)))
        self.translation_unit = translation_unit
        self.norm = norm
        self.sign_invariant = bool(sign_invariant)

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
        lt, lq = pose_loss_terms(pred, target, self.translation_unit, self.norm, self.sign_invariant)
        lt, lq = lt.mean(), lq.mean()
        loss = lt * torch.exp(-self.s_x) + self.s_x + lq * torch.exp(-self.s_q) + self.s_q
        return {
            "loss": loss,
            "loss_t": lt,
            "loss_q": lq,
            "s_x": self.s_x.detach(),
            "s_q": self.s_q.detach(),
        }


def _cell_samples(depth: torch.Tensor, out_hw: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Centres ``(vv, uu)`` (h, w) of an ``out_hw`` grid's cells in full-resolution pixel
    coordinates, and the nearest depth sample there ``(B, h, w)``."""
    _, H, W = depth.shape
    h, w = out_hw
    v = (torch.arange(h, device=depth.device, dtype=depth.dtype) + 0.5) * (H / h) - 0.5
    u = (torch.arange(w, device=depth.device, dtype=depth.dtype) + 0.5) * (W / w) - 0.5
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    Z = depth[:, vv.round().clamp(0, H - 1).long(), uu.round().clamp(0, W - 1).long()]
    return vv, uu, Z


def rigid_flow(depth: torch.Tensor, K: torch.Tensor, T_c_cs: torch.Tensor, out_hw: tuple[int, int]
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """Ground-truth optical flow current → desired of a static scene, on a coarse grid.

    Pixel ``p`` of the current image (depth ``Z``) sees ``X = Z K⁻¹ p`` (current camera frame);
    the desired camera sees it at ``p* = π(K · T_cs_c · X)`` with ``T_cs_c = inv(T_c_cs)``.

    Args:
        depth: (B, H, W) current depth in metres (0 = invalid), at the network input size.
        K: (B, 3, 3) intrinsics of that size (OpenCV pixel convention).
        T_c_cs: (B, 4, 4) desired camera in the current camera frame.
        out_hw: (h, w) of the flow map (H/4, W/4 for FlowNetS).

    Returns:
        flow (B, 2, h, w) in pixels of the coarse map, valid mask (B, h, w).
    """
    B, H, W = depth.shape
    h, w = out_hw
    sy, sx = H / h, W / w
    vv, uu, Z = _cell_samples(depth, out_hw)
    K_cells = K[:, None, None]  # (B, 1, 1, 3, 3): one camera per sample, broadcast over cells
    X = backproject_pixels(torch.stack([uu, vv], dim=-1), Z, K_cells)  # (B, h, w, 3)
    R, t = T_c_cs[:, :3, :3], T_c_cs[:, :3, 3]
    # X_cs = R^T (X - t)
    Xs = torch.einsum("bji,bhwj->bhwi", R, X - t[:, None, None, :])
    Zs = Xs[..., 2]
    valid = (Z > 0) & (Zs > 1e-3)
    # a unit depth where invalid: keeps the projection (and its gradient) finite there
    Zs_safe = torch.where(valid, Zs, torch.ones_like(Zs))
    uvs = project_points(torch.cat([Xs[..., :2], Zs_safe[..., None]], dim=-1), K_cells)  # (B, h, w, 2)
    flow = torch.stack([(uvs[..., 0] - uu) / sx, (uvs[..., 1] - vv) / sy], dim=1)
    valid = valid & torch.isfinite(flow).all(dim=1) & (flow.abs().amax(dim=1) < max(h, w))
    return torch.where(valid[:, None], flow, torch.zeros_like(flow)), valid


def coarse_inverse_depth(depth: torch.Tensor, out_hw: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse depth (1/m) ``(B, h, w)`` of a ``(B, H, W)`` depth map (m, 0 = invalid) at the
    cell centres of an ``(h, w)`` grid — the same nearest samples as :func:`rigid_flow` — and
    its valid mask."""
    _, _, Z = _cell_samples(depth, out_hw)
    valid = Z > 1e-3
    return torch.where(valid, 1.0 / Z.clamp_min(1e-3), torch.zeros_like(Z)), valid


def flow_epe(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean end-point error over valid cells (0 when none is valid)."""
    err = torch.linalg.vector_norm(pred - gt, dim=1)
    n = valid.sum().clamp(min=1)
    return (err * valid).sum() / n


