"""A pose head with the geometry built in: a weighted least-squares solve of the rigid-flow
equation inside the network (``model=flownetc_rigid``).

Why: the paper's head flattens the 2-channel flow map into fully connected layers, which must
learn the projective geometry of a rigid scene from data. On the CPU budget it learned rotation
(a near-global image shift) but not translation (a depth-weighted, parallax-carrying flow
pattern). Here the network predicts, on its 1/4-resolution grid, the flow ``f``, an inverse
depth ``ρ`` and a confidence ``w``; the relative pose then follows from

    f(x) ≈ L(x, ρ(x)) · ξ,      ξ = (t, θu) of T_c_cs (desired camera in the current frame)

with ``L`` the classical 2×6 interaction matrix of an image point (Chaumette & Hutchinson
2006; :func:`vs_lightning.camera.point_interaction_matrix`) in normalised coordinates
``x = (u − c) / f``::

    L = [[−ρ,  0, ρx,    xy, −(1+x²),  y],
         [ 0, −ρ, ρy, 1+y²,     −xy, −x]]

solved by weighted, damped least squares and refined by Gauss–Newton steps on the exact
rigid-flow model (``gn_iterations``). The network still receives only the two images: the
focal length is a learnable parameter (initialised from ``fovy_deg``), the inverse depth is
predicted from the images (its training labels come from rendered depth, as the flow's do).
Translation's scale comes from the predicted inverse depth, so a depth error acts as a gain
on the translation, not as a wrong direction.

Shapes: images ``(B, 3, H, W)``; maps ``(B, ·, h, w)`` with ``(h, w) = flow_map_size((H, W))``;
flow in cells of that map (as :func:`vs_lightning.models.losses.rigid_flow`); inverse depth in
1/m; output ``(B, 7) = [t (m), q wxyz]`` (unit quaternion, ``w ≥ 0``) like every pose network;
rotations by :mod:`vs_lightning.geometry_torch`. Everything is plain tensor algebra (no
``torch.linalg``), so the network exports to ONNX.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from vs_lightning.camera import PinholeCamera, point_interaction_matrix
from vs_lightning.geometry_torch import axis_angle_to_matrix, axis_angle_to_quaternion
from vs_lightning.models.flownet import FlowNetC, flow_map_size
from vs_lightning.models.photometric import make_input_norm

__all__ = ["FlowNetCRigidPose", "solve_spd", "rigid_point_flow"]


def solve_spd(A: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``A⁻¹ b`` for symmetric positive-definite ``A (B, n, n)`` and ``b (B, n)`` by an
    unrolled Cholesky factorisation (n small, e.g. 6) when tracing / exporting to ONNX (which has
    no ``linalg`` ops), ``torch.linalg.solve`` otherwise."""
    if not (torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()):
        return torch.linalg.solve(A, b)  # same result, one kernel instead of ~100 small ops
    n = A.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = A[:, j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = torch.sqrt(s.clamp_min(1e-12))
        for i in range(j + 1, n):
            s = A[:, i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    y = []
    for i in range(n):  # L y = b
        s = b[:, i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y.append(s / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):  # Lᵀ x = y
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s / L[i][i]
    return torch.stack(x, dim=-1)


def rigid_point_flow(x: torch.Tensor, y: torch.Tensor, rho: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """Exact displacement ``(B, N, 2)`` of normalised points ``x, y, rho (B, N)`` seen from the
    desired camera ``T_c_cs = (R(θu), t)``, ``xi = (t, θu) (B, 6)``: ``X = (x, y, 1)/ρ``,
    ``X* = Rᵀ (X − t)``, displacement ``π(X*) − (x, y)``."""
    R = axis_angle_to_matrix(xi[:, 3:])  # (B, 3, 3)
    t = xi[:, :3]
    # Rᵀ (X − t) scaled by ρ (projection is scale-free): Rᵀ ((x, y, 1) − ρ t)
    P = torch.stack([x, y, torch.ones_like(x)], dim=-1) - rho[..., None] * t[:, None, :]
    Ps = torch.einsum("bji,bnj->bni", R, P)
    zs = Ps[..., 2].clamp_min(1e-3)  # points that would pass behind the camera: clamp, not NaN
    return torch.stack([Ps[..., 0] / zs - x, Ps[..., 1] / zs - y], dim=-1)


class FlowNetCRigidPose(nn.Module):
    """:class:`~vs_lightning.models.flownet.FlowNetC` (soft-argmax matching) whose 1/4-resolution
    features feed a small convolutional head predicting inverse depth and confidence; the pose
    is the weighted least-squares rigid motion of the predicted flow (module docstring).

    ``forward(current, desired) -> (B, 7)``; ``forward_with_aux`` also returns the flow pyramid,
    the inverse-depth map ``(B, 1, h, w)`` and the confidence map ``(B, 1, h, w)`` for their
    auxiliary losses.

    Args:
        width, batch_norm, max_displacement, soft_argmax, fine_displacement: the FlowNetC
            backbone's (``fine_displacement > 0``: a second matching stage at 1/4 after warping).
        image_size: (H, W) of the input.
        fovy_deg: initial vertical field of view of the learnable focal length (the renders'
            60°; a user camera's field of view need not be known: the focal is learned).
        head_channels: channels of the inverse-depth / confidence head.
        gn_iterations: Gauss–Newton refinements on the exact rigid-flow model after the
            linear solve (0: the first-order solution only).
        damping: Levenberg–Marquardt damping relative to the mean diagonal of the normal
            matrix: keeps the solve well-posed on blank or low-parallax views.
        init_inverse_depth: the inverse depth (1/m) the head starts from (≈ 1 / the median
            scene distance of the renders).
        symmetric: ``forward`` (inference) estimates both directions, (current, desired) and
            (desired, current), and averages the first with the inverse of the second: the
            estimator's bias cancels and identical images give exactly zero motion, at twice the
            network cost. Training (``forward_with_aux``) runs one direction.
        input_norm: ``"none"`` (the input contract's mean-subtracted RGB goes to conv1) or
            ``"lcn"``: per-channel local contrast normalisation first
            (:class:`~vs_lightning.models.photometric.LocalContrastNorm`, Gaussian ``lcn_sigma_px``
            input pixels, floor ``lcn_eps``), which cancels a change of light's per-channel gain
            and slow shading; no weights, so checkpoints load either way.
    """

    def __init__(
        self,
        width: float = 0.25,
        image_size: Sequence[int] = (96, 128),
        batch_norm: bool = False,
        max_displacement: int = 4,
        soft_argmax: bool = True,
        fine_displacement: int = 0,
        fovy_deg: float = 60.0,
        head_channels: int = 32,
        gn_iterations: int = 2,
        damping: float = 1e-3,
        init_inverse_depth: float = 0.5,
        symmetric: bool = True,
        input_norm: str = "none",
        lcn_sigma_px: float = 4.0,
        lcn_eps: float = 0.01,
    ) -> None:
        super().__init__()
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.input_norm = make_input_norm(str(input_norm), sigma_px=lcn_sigma_px, eps=lcn_eps)
        if not 1.0 < float(fovy_deg) < 179.0:
            raise ValueError(f"fovy_deg must be in (1, 179), got {fovy_deg}")
        if int(gn_iterations) < 0:
            raise ValueError(f"gn_iterations must be >= 0, got {gn_iterations}")
        if not float(damping) >= 0:
            raise ValueError(f"damping must be >= 0, got {damping}")
        self.flownet = FlowNetC(width=width, batch_norm=batch_norm, max_displacement=max_displacement,
                                soft_argmax=soft_argmax, fine_displacement=fine_displacement)
        self.gn_iterations = int(gn_iterations)
        self.symmetric = bool(symmetric)
        self.damping = float(damping)
        H, W = self.image_size
        h, w = flow_map_size(self.image_size)
        self.cell = (H / h, W / w)  # input pixels per map cell (y, x)
        # learnable focal length (input pixels), log-parametrised; the principal point is the centre
        f0 = PinholeCamera.from_fov(W, H, float(fovy_deg)).focal
        self.log_focal = nn.Parameter(torch.tensor(math.log(f0)))
        # cell centres in input pixels, relative to the image centre (as rigid_flow's grid)
        v = (torch.arange(h, dtype=torch.float32) + 0.5) * self.cell[0] - 0.5 - (H - 1) / 2.0
        u = (torch.arange(w, dtype=torch.float32) + 0.5) * self.cell[1] - 0.5 - (W - 1) / 2.0
        vv, uu = torch.meshgrid(v, u, indexing="ij")
        self.register_buffer("grid_uv", torch.stack([uu, vv])[None], persistent=False)  # (1, 2, h, w)
        cin = self.flownet.feature_channels + 2 + 2  # features at 1/4, flow2, pixel coordinates
        k = int(head_channels)
        self.head = nn.Sequential(
            nn.Conv2d(cin, k, 3, padding=1), nn.LeakyReLU(0.1, inplace=True),
            nn.Conv2d(k, k, 3, padding=1), nn.LeakyReLU(0.1, inplace=True),
            nn.Conv2d(k, 2, 3, padding=1),
        )
        with torch.no_grad():  # start at a flat inverse depth and uniform confidence
            self.head[-1].weight.mul_(0.01)
            self.head[-1].bias.copy_(torch.tensor([math.log(math.expm1(float(init_inverse_depth))), 0.0]))

    @property
    def backbone(self) -> nn.Module:
        return self.flownet

    @property
    def focal(self) -> torch.Tensor:
        """The learned focal length in input pixels."""
        return self.log_focal.exp()

    def encode(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-image part of the network: ``(N, 3, H, W) -> (conv2, conv3)``. A servo loop
        encodes its desired image once (:meth:`pose_from_features`)."""
        if not torch.jit.is_tracing() and tuple(images.shape[-2:]) != self.image_size:
            raise ValueError(f"input is {tuple(images.shape[-2:])} (H, W) but the network was built for "
                             f"image_size={self.image_size}")
        return self.flownet.encode(self.input_norm(images))

    def maps_from(self, a2, a3, b2, b3):
        """Flow pyramid, inverse depth and confidence of encoded images ``a`` (current) and ``b``."""
        flows, feats = self.flownet.match(a2, a3, b2, b3, pyramid=True, features=True)
        flow2 = flows[0]
        coords = (self.grid_uv / (0.5 * self.image_size[1])).expand(flow2.shape[0], -1, -1, -1)
        out = self.head(torch.cat([feats, flow2, coords], dim=1))
        inv_depth = nn.functional.softplus(out[:, :1])
        confidence = torch.sigmoid(out[:, 1:2])
        return flows, inv_depth, confidence

    def adapt_to_source_size(self, source_image_size: Sequence[int]) -> float | None:
        """After loading weights trained at input size ``(H, W)`` ``source_image_size``: keep their
        field of view — the learned focal is in input pixels, so it scales with the width (the
        principal point is the centre either way). Returns the factor, or None at the same width."""
        factor = float(self.image_size[1]) / float(source_image_size[1])
        if factor == 1.0:
            return None
        with torch.no_grad():
            self.log_focal.add_(math.log(factor))
        return factor

    def solve(self, flow: torch.Tensor, inv_depth: torch.Tensor, confidence: torch.Tensor) -> torch.Tensor:
        """``ξ = (t, θu) (B, 6)`` from flow ``(B, 2, h, w)`` (cells), inverse depth and confidence
        ``(B, 1, h, w)``: damped weighted least squares, then Gauss–Newton on the exact model."""
        B = flow.shape[0]
        f = self.focal
        xy = (self.grid_uv / f).flatten(2).expand(B, -1, -1)  # (B, 2, N) normalised coordinates
        x, y = xy[:, 0], xy[:, 1]
        scale = torch.tensor(self.cell, dtype=flow.dtype, device=flow.device).flip(0)  # (x, y) px per cell
        obs = (flow.flatten(2) * scale[None, :, None] / f).transpose(1, 2)  # (B, N, 2) normalised
        rho = inv_depth.flatten(1)
        wgt = confidence.flatten(1)
        wgt = wgt / wgt.mean(dim=1, keepdim=True).clamp_min(1e-6)
        Lm = point_interaction_matrix(x, y, rho)  # (B, N, 2, 6)
        eye = torch.eye(6, dtype=Lm.dtype, device=Lm.device)

        def damped_normal(w: torch.Tensor) -> torch.Tensor:  # Σ w LᵀL + μ·mean(diag)·I
            A = torch.einsum("bn,bnki,bnkj->bij", w, Lm, Lm)
            mu = self.damping * torch.diagonal(A, dim1=1, dim2=2).mean(dim=1) + 1e-9
            return A + mu[:, None, None] * eye

        A = damped_normal(wgt)
        xi = solve_spd(A, torch.einsum("bn,bnki,bnk->bi", wgt, Lm, obs))
        for _ in range(self.gn_iterations):
            r = obs - rigid_point_flow(x, y, rho, xi)
            xi = xi + solve_spd(A, torch.einsum("bn,bnki,bnk->bi", wgt, Lm, r))
        return xi

    def _pose(self, flows, inv_depth, confidence) -> torch.Tensor:
        xi = self.solve(flows[0], inv_depth, confidence)
        q = axis_angle_to_quaternion(xi[:, 3:])
        return torch.cat([xi[:, :3], q], dim=1)

    def pose_from_features(self, cur2: torch.Tensor, cur3: torch.Tensor, des2: torch.Tensor,
                           des3: torch.Tensor) -> torch.Tensor:
        """The pose ``(B, 7)`` from both images' :meth:`encode` outputs (everything after the
        encoder; symmetric inference included)."""
        if not self.symmetric:
            return self._pose(*self.maps_from(cur2, cur3, des2, des3))
        # both directions in one batch: (current, desired) gives T_c_cs, (desired, current) its
        # inverse; their mean cancels the estimator's content-dependent bias, and two identical
        # images give zero rotation and a second-order-small translation (the end of a servo run)
        B = cur2.shape[0]
        a2, b2 = torch.cat([cur2, des2]), torch.cat([des2, cur2])
        flows, inv_depth, confidence = self.maps_from(a2, torch.cat([cur3, des3]), b2, torch.cat([des3, cur3]))
        xi = self.solve(flows[0], inv_depth, confidence)
        fwd, bwd = xi[:B], xi[B:]
        R_b = axis_angle_to_matrix(bwd[:, 3:])
        t = 0.5 * (fwd[:, :3] - torch.einsum("bji,bj->bi", R_b, bwd[:, :3]))  # inv(T): t' = −Rᵀt
        w = 0.5 * (fwd[:, 3:] - bwd[:, 3:])  # inv(T): θu' = −θu
        return torch.cat([t, axis_angle_to_quaternion(w)], dim=1)

    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        B = current.shape[0]
        conv2, conv3 = self.encode(torch.cat([current, desired]))  # each image encoded once
        return self.pose_from_features(conv2[:B], conv3[:B], conv2[B:], conv3[B:])

    def forward_with_flow(self, current: torch.Tensor, desired: torch.Tensor
                          ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        pose, aux = self.forward_with_aux(current, desired)
        return pose, aux["flows"]

    def forward_with_aux(self, current: torch.Tensor, desired: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """``(pose (B, 7), {"flows": [flow2 … flow6], "inv_depth": (B, 1, h, w),
        "confidence": (B, 1, h, w)})``."""
        B = current.shape[0]
        conv2, conv3 = self.encode(torch.cat([current, desired]))
        a2, b2 = conv2[:B], conv2[B:]
        flows, inv_depth, confidence = self.maps_from(a2, conv3[:B], b2, conv3[B:])
        pose = self._pose(flows, inv_depth, confidence)
        return pose, {"flows": flows, "inv_depth": inv_depth, "confidence": confidence}
