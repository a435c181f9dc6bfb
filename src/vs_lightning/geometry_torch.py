"""The rotation maths the networks need, for torch tensors with any leading batch shape.

The conventions are :mod:`vs_lightning.geometry`'s: quaternions ``(w, x, y, z)`` (scalar first),
unit, canonical sign ``w >= 0``; θu axis-angle vectors in radians; pose vectors
``[tx, ty, tz, qw, qx, qy, qz]``. Every function keeps its input's dtype and device, is
differentiable with finite gradients at the identity, and uses only elementwise tensor algebra,
so it traces into an ONNX graph. (The numpy side, :mod:`vs_lightning.geometry`, never imports
torch; the two agree to rounding, ``tests/test_geometry.py``.)
"""

from __future__ import annotations

import torch

__all__ = ["quaternion_to_matrix", "axis_angle_to_quaternion", "axis_angle_to_matrix", "normalize_quaternion",
           "quaternion_angle"]


def _canonical(q: torch.Tensor) -> torch.Tensor:
    return q * torch.where(q[..., :1] < 0, -torch.ones_like(q[..., :1]), torch.ones_like(q[..., :1]))


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of unit quaternions.

    Args:
        q: unit quaternions ``(w, x, y, z)`` (scalar first; not normalised here:
            :func:`normalize_quaternion` first for raw ones), shape :math:`(..., 4)`.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def axis_angle_to_quaternion(rotvec: torch.Tensor) -> torch.Tensor:
    """Unit quaternions of axis-angle vectors θu.

    ``θ = sqrt(|θu|² + 1e-12)`` never reaches 0 (a finite gradient at the identity), and
    ``sin(θ/2)/θ`` is its Taylor series ``1/2 − θ²/48`` below ``θ = 1e-4``.

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Unit quaternions ``(w, x, y, z)`` (scalar first) with ``w >= 0`` (a vector with
        ``|θ| > π`` gives the same rotation by ``2π − |θ|``), shape :math:`(..., 4)`.
    """
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)
    theta = torch.sqrt(theta2 + 1e-12)
    half = 0.5 * theta
    k = torch.where(theta2 < 1e-8, 0.5 - theta2 / 48.0, torch.sin(half) / theta)
    return _canonical(torch.cat([torch.cos(half), rotvec * k], dim=-1))


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of axis-angle vectors θu (through :func:`axis_angle_to_quaternion`).

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    return quaternion_to_matrix(axis_angle_to_quaternion(rotvec))


def normalize_quaternion(q: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Unit quaternions with canonical sign ``w >= 0``: ``±q / max(‖q‖, eps)``.

    For raw network outputs: ``eps`` keeps a (near-)zero quaternion finite.

    Args:
        q: quaternions ``(w, x, y, z)`` (scalar first) of any norm, shape :math:`(..., 4)`.
        eps: floor of the norm.

    Returns:
        Unit quaternions with ``w >= 0`` (zero stays zero), shape :math:`(..., 4)`.
    """
    return _canonical(q / torch.clamp(torch.linalg.vector_norm(q, dim=-1)[..., None], min=eps))


def quaternion_angle(q_a: torch.Tensor, q_b: torch.Tensor) -> torch.Tensor:
    """Angle of the rotation between two orientations: ``2·atan2(‖v‖, |w|)`` of ``q̄_a ⊗ q_b``.

    Invariant to the sign and the norm of either quaternion (neither is normalised here) and
    accurate at 0 and near π.

    Args:
        q_a: quaternions ``(w, x, y, z)`` (scalar first), shape :math:`(..., 4)`.
        q_b: the same, broadcastable against ``q_a``.

    Returns:
        Angles in radians in ``[0, π]``, shape :math:`(...)`.
    """
    aw, ax, ay, az = q_a[..., 0], -q_a[..., 1], -q_a[..., 2], -q_a[..., 3]  # the conjugate q̄_a
    bw, bx, by, bz = q_b[..., 0], q_b[..., 1], q_b[..., 2], q_b[..., 3]
    w = aw * bw - ax * bx - ay * by - az * bz
    v = torch.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], -1)
    return 2.0 * torch.atan2(torch.linalg.vector_norm(v, dim=-1), torch.abs(w))
