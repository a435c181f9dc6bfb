"""SO(3)/SE(3) maths for numpy arrays and torch tensors, with any leading batch shape.

Conventions (the one place they are written down):

- ``T_a_b``: 4×4 rigid transform taking points in frame ``b`` to frame ``a``
  (the pose of ``b`` in ``a``): ``p_a = R_a_b @ p_b + t_a_b``.
- Camera frame: OpenCV (x right, y down, z forward).
- Quaternions ``(w, x, y, z)``, unit norm, canonical sign ``w >= 0``. Inputs of any
  nonzero norm are normalised; outputs are unit and canonical.
- Pose vector ``[tx, ty, tz, qw, qx, qy, qz]``.
- Twist ``xi = [vx, vy, vz, wx, wy, wz]`` (linear first), expressed in the camera
  (body) frame: ``T_w_c(t + dt) = T_w_c(t) @ se3_exp(xi * dt)``.
- θu: axis-angle vector in radians, ``|θ| in [0, π]`` on output.
- Label of a pair: ``T_c_cs = relative_pose(T_w_c, T_w_cs) = inv(T_w_c) @ T_w_cs``.

Every public function accepts ``numpy.ndarray`` or ``torch.Tensor`` inputs of shape
``(..., k)``/``(..., k, k)``, float32 or float64, and returns the same array type,
dtype and device. The torch paths are differentiable, with finite gradients at the
identity (small-angle Taylor branches and "safe" square roots). torch is never
imported by this module: a tensor can only exist if the caller imported torch.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = [
    "quaternion_to_matrix",
    "matrix_to_quaternion",
    "quaternion_multiply",
    "quaternion_conjugate",
    "normalize_quaternion",
    "quaternion_angle",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "quaternion_to_axis_angle",
    "axis_angle_to_quaternion",
    "make_transform",
    "invert_transform",
    "relative_pose",
    "se3_exp",
    "se3_log",
    "pose_to_matrix",
    "matrix_to_pose",
    "rotation_angle",
    "rotation_error_deg",
    "translation_error",
    "euler_to_matrix",
    "integrate_twist",
]

Array = Any  # numpy.ndarray | torch.Tensor


# --------------------------------------------------------------------------- backend


class _NumpyOps:
    """The handful of array operations geometry needs, for numpy."""

    is_torch = False

    def __init__(self, dtype: np.dtype) -> None:
        self.dtype = dtype

    def const(self, v: Any) -> np.ndarray:
        return np.asarray(v, dtype=self.dtype)

    def eye(self, n: int) -> np.ndarray:
        return np.eye(n, dtype=self.dtype)

    def stack(self, xs: list, axis: int = -1) -> np.ndarray:
        return np.stack(xs, axis=axis)

    def cat(self, xs: list, axis: int = -1) -> np.ndarray:
        return np.concatenate(xs, axis=axis)

    def sum(self, x: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.sum(x, axis=axis)

    def norm(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x, axis=-1)

    abs = staticmethod(np.abs)

    sqrt = staticmethod(np.sqrt)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan2 = staticmethod(np.arctan2)
    where = staticmethod(np.where)
    zeros_like = staticmethod(np.zeros_like)
    ones_like = staticmethod(np.ones_like)
    broadcast_to = staticmethod(np.broadcast_to)
    broadcast_shapes = staticmethod(np.broadcast_shapes)

    def maximum(self, x: np.ndarray, v: float) -> np.ndarray:
        return np.maximum(x, v)

    def take_rows(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """``x[..., idx[...], :]`` for ``x`` of shape (..., n, m), ``idx`` of shape (...)."""
        idx = np.asarray(idx)[..., None, None]
        return np.take_along_axis(x, idx, axis=-2)[..., 0, :]

    def argmax(self, x: np.ndarray) -> np.ndarray:
        return np.argmax(x, axis=-1)

    def out(self, x: Any) -> np.ndarray:
        return np.asarray(x, dtype=self.dtype)


class _TorchOps:
    """The same operations for torch (dtype/device of the reference tensor)."""

    is_torch = True

    def __init__(self, torch: Any, dtype: Any, device: Any) -> None:
        self.t = torch
        self.dtype = dtype
        self.device = device
        self.sqrt = torch.sqrt
        self.sin = torch.sin
        self.cos = torch.cos
        self.atan2 = torch.atan2
        self.where = torch.where
        self.zeros_like = torch.zeros_like
        self.ones_like = torch.ones_like
        self.broadcast_to = torch.broadcast_to
        self.broadcast_shapes = torch.broadcast_shapes

    def const(self, v: Any) -> Any:
        return self.t.as_tensor(v, dtype=self.dtype, device=self.device)

    def eye(self, n: int) -> Any:
        return self.t.eye(n, dtype=self.dtype, device=self.device)

    def stack(self, xs: list, axis: int = -1) -> Any:
        return self.t.stack(xs, dim=axis)

    def cat(self, xs: list, axis: int = -1) -> Any:
        return self.t.cat(xs, dim=axis)

    def sum(self, x: Any, axis: int = -1) -> Any:
        return self.t.sum(x, dim=axis)

    def norm(self, x: Any) -> Any:
        return self.t.linalg.vector_norm(x, dim=-1)

    def abs(self, x: Any) -> Any:
        return self.t.abs(x)

    def maximum(self, x: Any, v: float) -> Any:
        return self.t.clamp(x, min=v)

    def take_rows(self, x: Any, idx: Any) -> Any:
        return self.t.take_along_dim(x, idx[..., None, None], dim=-2)[..., 0, :]

    def argmax(self, x: Any) -> Any:
        return self.t.argmax(x, dim=-1)

    def out(self, x: Any) -> Any:
        return x


def _prep(*xs: Any) -> tuple:
    """Pick the backend from the inputs and convert them all to one float dtype.

    Any torch tensor among the inputs selects torch (dtype: the promoted floating
    dtype of the tensors, else torch's default; device: the first tensor's); other
    inputs are converted to it. Otherwise numpy (dtype: promoted floating dtype of
    the ndarray inputs, else float64). Returns ``(ops, *converted)``.
    """
    torch = sys.modules.get("torch")
    tensors = [x for x in xs if torch is not None and isinstance(x, torch.Tensor)]
    if tensors:
        floats = [x.dtype for x in tensors if x.is_floating_point()]
        dtype = floats[0] if floats else torch.get_default_dtype()
        for d in floats[1:]:
            dtype = torch.promote_types(dtype, d)
        device = tensors[0].device
        ops: Any = _TorchOps(torch, dtype, device)
        conv = [
            x.to(dtype) if isinstance(x, torch.Tensor) else torch.as_tensor(np.array(x, order="C"), dtype=dtype, device=device)
            for x in xs
        ]
        return (ops, *conv)
    arrs = [np.asarray(x) for x in xs]
    floats = [a.dtype for a, x in zip(arrs, xs) if isinstance(x, (np.ndarray, np.generic)) and np.issubdtype(a.dtype, np.floating)]
    dtype = np.result_type(*floats) if floats else np.dtype(np.float64)
    ops = _NumpyOps(dtype)
    return (ops, *[a.astype(dtype, copy=False) for a in arrs])


def _check(x: Any, tail: tuple, name: str, func: str) -> None:
    shape = tuple(x.shape)
    if len(shape) < len(tail) or shape[len(shape) - len(tail) :] != tail:
        want = ", ".join(["..."] + [str(n) for n in tail])
        raise VSLightningError(f"geometry.{func}: {name} must have shape ({want}), got {shape}")


def _small_threshold(ops: Any) -> float:
    """θ² below which the Taylor branches are used (θ < 0.01 in float64, 0.2 otherwise)."""
    is64 = (ops.dtype == ops.t.float64) if ops.is_torch else (ops.dtype == np.float64)
    return 1e-4 if is64 else 4e-2


def _safe_sqrt(ops: Any, x: Any) -> Any:
    """sqrt(max(x, 0)) with a zero (not infinite) gradient at 0."""
    pos = x > 0
    return ops.where(pos, ops.sqrt(ops.where(pos, x, ops.ones_like(x))), ops.zeros_like(x))


def _poly(t: Any, coeffs: tuple) -> Any:
    """c0 + c1 t + c2 t² + ... (Horner)."""
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = c + t * acc
    return acc


# Taylor coefficients in t = θ².
_SIN_X = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880)  # sin θ / θ
_ONE_MINUS_COS = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)  # (1 − cos θ) / θ²
_X_MINUS_SIN = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)  # (θ − sin θ) / θ³
_LOG_D = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)  # (1 − (θ/2) cot(θ/2)) / θ²
_COS_HALF = (1.0, -1 / 8, 1 / 384, -1 / 46080, 1 / 10321920)  # cos(θ/2)
_SIN_HALF_X = (1 / 2, -1 / 48, 1 / 3840, -1 / 645120, 1 / 185794560)  # sin(θ/2) / θ
_ASIN_X = (1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152, 63 / 2816)  # asin(s) / s, in s²


def _angle_parts(ops: Any, w: Any) -> tuple:
    """For rotation vectors w (..., 3): (θ², small mask, θ safe for division)."""
    t2 = ops.sum(w * w)
    small = t2 < _small_threshold(ops)
    theta = ops.sqrt(ops.where(small, ops.ones_like(t2), t2))
    return t2, small, theta


def _hat(ops: Any, w: Any) -> Any:
    """Skew-symmetric matrix [w]× of shape (..., 3, 3)."""
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = ops.zeros_like(x)
    return ops.stack([ops.stack([o, -z, y]), ops.stack([z, o, -x]), ops.stack([-y, x, o])], axis=-2)


def _canonical(ops: Any, q: Any) -> Any:
    """Flip quaternions (..., 4) to w >= 0."""
    sign = ops.where(q[..., :1] < 0, -ops.ones_like(q[..., :1]), ops.ones_like(q[..., :1]))
    return q * sign


def _normalize(ops: Any, q: Any) -> Any:
    return q / ops.sqrt(ops.sum(q * q))[..., None]


def _rotmat(ops: Any, w: Any) -> tuple:
    """Rodrigues: R(w), plus (t2, small, theta, K, K²) for reuse."""
    t2, small, theta = _angle_parts(ops, w)
    a = ops.where(small, _poly(t2, _SIN_X), ops.sin(theta) / theta)
    half = ops.sin(theta / 2)
    b = ops.where(small, _poly(t2, _ONE_MINUS_COS), 2 * half * half / ops.where(small, ops.ones_like(t2), t2))
    K = _hat(ops, w)
    K2 = K @ K
    R = ops.eye(3) + a[..., None, None] * K + b[..., None, None] * K2
    return R, t2, small, theta, b, K, K2


# ----------------------------------------------------------------------- rotations


def quaternion_to_matrix(q: Array) -> Array:
    """Convert quaternions to rotation matrices.

    Args:
        q: quaternions ``(w, x, y, z)`` of any nonzero norm (normalised here),
            shape :math:`(..., 4)`. ``q`` and ``-q`` give the same matrix.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    ops, q = _prep(q)
    _check(q, (4,), "q", "quaternion_to_matrix")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2.0 / ops.sum(q * q)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R = ops.stack(
        [
            ops.stack([1 - s * (yy + zz), s * (xy - wz), s * (xz + wy)]),
            ops.stack([s * (xy + wz), 1 - s * (xx + zz), s * (yz - wx)]),
            ops.stack([s * (xz - wy), s * (yz + wx), 1 - s * (xx + yy)]),
        ],
        axis=-2,
    )
    return ops.out(R)


def matrix_to_quaternion(R: Array) -> Array:
    """Convert rotation matrices to unit quaternions with canonical sign.

    Shepperd's method: the quaternion is computed from whichever of
    ``4w², 4x², 4y², 4z²`` (read off the diagonal) is largest, so it is accurate for
    every rotation, including angles at or near π.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        Unit quaternions ``(w, x, y, z)`` with ``w >= 0``, shape :math:`(..., 4)`.
    """
    ops, R = _prep(R)
    _check(R, (3, 3), "R", "matrix_to_quaternion")
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    d = ops.stack(
        [
            1 + m00 + m11 + m22,  # 4 w²
            1 + m00 - m11 - m22,  # 4 x²
            1 - m00 + m11 - m22,  # 4 y²
            1 - m00 - m11 + m22,  # 4 z²
        ]
    )
    q_abs = _safe_sqrt(ops, d)  # 2|w|, 2|x|, 2|y|, 2|z|
    # Row i is 4·q_i·q (up to sign): divide by 2·q_abs_i for the quaternion.
    cand = ops.stack(
        [
            ops.stack([d[..., 0], m21 - m12, m02 - m20, m10 - m01]),
            ops.stack([m21 - m12, d[..., 1], m10 + m01, m02 + m20]),
            ops.stack([m02 - m20, m10 + m01, d[..., 2], m12 + m21]),
            ops.stack([m10 - m01, m20 + m02, m21 + m12, d[..., 3]]),
        ],
        axis=-2,
    )
    # max(q_abs) >= 1 for a rotation; the floor only keeps unused rows finite.
    cand = cand / (2 * ops.maximum(q_abs, 0.1))[..., None]
    q = ops.take_rows(cand, ops.argmax(d))
    q = _canonical(ops, _normalize(ops, q))
    return ops.out(q)


def quaternion_multiply(q_a: Array, q_b: Array) -> Array:
    """Hamilton product ``q_a ⊗ q_b`` (the rotation ``q_b`` first, then ``q_a``).

    Args:
        q_a: quaternions ``(w, x, y, z)``, shape :math:`(..., 4)`; not normalised here.
        q_b: the same, broadcastable against ``q_a``.

    Returns:
        The products, shape :math:`(..., 4)` (unit if both inputs are).
    """
    ops, q_a, q_b = _prep(q_a, q_b)
    _check(q_a, (4,), "q_a", "quaternion_multiply")
    _check(q_b, (4,), "q_b", "quaternion_multiply")
    aw, ax, ay, az = q_a[..., 0], q_a[..., 1], q_a[..., 2], q_a[..., 3]
    bw, bx, by, bz = q_b[..., 0], q_b[..., 1], q_b[..., 2], q_b[..., 3]
    q = ops.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )
    return ops.out(q)


def quaternion_conjugate(q: Array) -> Array:
    """Conjugate ``(w, −x, −y, −z)``: the inverse rotation of a unit quaternion.

    Args:
        q: quaternions ``(w, x, y, z)``, shape :math:`(..., 4)`.

    Returns:
        The conjugates, shape :math:`(..., 4)`.
    """
    ops, q = _prep(q)
    _check(q, (4,), "q", "quaternion_conjugate")
    return ops.out(ops.cat([q[..., :1], -q[..., 1:]]))


def normalize_quaternion(q: Array, eps: float = 1e-8) -> Array:
    """Unit quaternions with canonical sign ``w >= 0``: ``±q / max(‖q‖, eps)``.

    For raw network outputs: ``eps`` keeps a (near-)zero quaternion finite instead of
    raising or dividing by zero.

    Args:
        q: quaternions ``(w, x, y, z)`` of any norm, shape :math:`(..., 4)`.
        eps: floor of the norm.

    Returns:
        Unit quaternions with ``w >= 0`` (zero stays zero), shape :math:`(..., 4)`.
    """
    ops, q = _prep(q)
    _check(q, (4,), "q", "normalize_quaternion")
    return ops.out(_canonical(ops, q / ops.maximum(ops.norm(q)[..., None], eps)))


def quaternion_angle(q_a: Array, q_b: Array) -> Array:
    """Angle of the rotation between two orientations, ``2·atan2(‖v‖, |w|)`` of ``q̄_a ⊗ q_b``.

    Sign-invariant (``q`` and ``−q`` are the same rotation) and accurate at 0 and near π.
    The ratio inside ``atan2`` does not depend on the norms of ``q_a`` and ``q_b``, so they
    need not be unit (they are not normalised here).

    Args:
        q_a: quaternions ``(w, x, y, z)``, shape :math:`(..., 4)`.
        q_b: the same, broadcastable against ``q_a``.

    Returns:
        Angles in radians in ``[0, π]``, shape :math:`(...)`.
    """
    ops, q_a, q_b = _prep(q_a, q_b)
    _check(q_a, (4,), "q_a", "quaternion_angle")
    _check(q_b, (4,), "q_b", "quaternion_angle")
    r = quaternion_multiply(quaternion_conjugate(q_a), q_b)
    return ops.out(2.0 * ops.atan2(ops.norm(r[..., 1:]), ops.abs(r[..., 0])))


def quaternion_to_axis_angle(q: Array) -> Array:
    """Convert quaternions to axis-angle vectors θu.

    Args:
        q: quaternions ``(w, x, y, z)`` of any nonzero norm, shape :math:`(..., 4)`.

    Returns:
        θu in radians with ``|θ| in [0, π]``, shape :math:`(..., 3)`.
    """
    ops, q = _prep(q)
    _check(q, (4,), "q", "quaternion_to_axis_angle")
    q = _canonical(ops, _normalize(ops, q))
    w, v = q[..., 0], q[..., 1:]
    n2 = ops.sum(v * v)  # sin²(θ/2)
    small = n2 < _small_threshold(ops)
    n = ops.sqrt(ops.where(small, ops.ones_like(n2), n2))
    # θ / sin(θ/2): 2·atan2(n, w)/n, or 2·asin(n)/n as a series near θ = 0.
    ratio = ops.where(small, 2 * _poly(n2, _ASIN_X), 2 * ops.atan2(n, w) / n)
    return ops.out(ratio[..., None] * v)


def axis_angle_to_quaternion(rotvec: Array) -> Array:
    """Convert axis-angle vectors θu to unit quaternions.

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Unit quaternions ``(w, x, y, z)``, canonical sign ``w >= 0`` (so a vector
        with ``|θ| > π`` maps to the equivalent rotation by ``2π − |θ|``),
        shape :math:`(..., 4)`.
    """
    ops, r = _prep(rotvec)
    _check(r, (3,), "rotvec", "axis_angle_to_quaternion")
    t2, small, theta = _angle_parts(ops, r)
    w = ops.where(small, _poly(t2, _COS_HALF), ops.cos(theta / 2))
    k = ops.where(small, _poly(t2, _SIN_HALF_X), ops.sin(theta / 2) / theta)
    q = ops.cat([w[..., None], k[..., None] * r])
    return ops.out(_canonical(ops, q))


def axis_angle_to_matrix(rotvec: Array) -> Array:
    """Convert axis-angle vectors θu to rotation matrices (Rodrigues' formula).

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    ops, r = _prep(rotvec)
    _check(r, (3,), "rotvec", "axis_angle_to_matrix")
    return ops.out(_rotmat(ops, r)[0])


def matrix_to_axis_angle(R: Array) -> Array:
    """Convert rotation matrices to axis-angle vectors θu.

    Goes through :func:`matrix_to_quaternion` and ``θ = 2·atan2(|v|, w)``, which is
    accurate at θ = 0 and near π. At exactly π the sign of ``u`` is arbitrary.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        θu in radians with ``|θ| in [0, π]``, shape :math:`(..., 3)`.
    """
    ops, R = _prep(R)
    _check(R, (3, 3), "R", "matrix_to_axis_angle")
    return quaternion_to_axis_angle(matrix_to_quaternion(R))


def rotation_angle(R: Array) -> Array:
    """Rotation angle of rotation matrices, ``atan2(‖vee(R − Rᵀ)‖, tr R − 1)``.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        Angles in radians in ``[0, π]``, shape :math:`(...)`.
    """
    ops, R = _prep(R)
    _check(R, (3, 3), "R", "rotation_angle")
    ax = ops.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]])
    s = _safe_sqrt(ops, ops.sum(ax * ax))  # 2 sin θ
    c = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1  # 2 cos θ
    return ops.out(ops.atan2(s, c))


def rotation_error_deg(R_a: Array, R_b: Array) -> Array:
    """Angle of ``R_aᵀ R_b`` in degrees.

    Args:
        R_a: rotation matrices, shape :math:`(..., 3, 3)`; transforms
            :math:`(..., 4, 4)` are accepted and their rotation block is used.
        R_b: the same, broadcastable against ``R_a``.

    Returns:
        Angles in degrees in ``[0, 180]``, shape :math:`(...)`.
    """
    ops, R_a, R_b = _prep(R_a, R_b)
    if tuple(R_a.shape[-2:]) == (4, 4):
        R_a = R_a[..., :3, :3]
    if tuple(R_b.shape[-2:]) == (4, 4):
        R_b = R_b[..., :3, :3]
    _check(R_a, (3, 3), "R_a", "rotation_error_deg")
    _check(R_b, (3, 3), "R_b", "rotation_error_deg")
    return ops.out(rotation_angle(R_a.swapaxes(-1, -2) @ R_b) * (180.0 / math.pi))


def euler_to_matrix(angles: Array, order: str = "xyz") -> Array:
    """Rotation matrices from Euler angles, with scipy's order convention.

    Lowercase ``order`` (``"xyz"``) means extrinsic rotations about the fixed axes,
    ``R = R_3(γ) R_2(β) R_1(α)``; uppercase (``"XYZ"``) means intrinsic rotations
    about the moving axes, ``R = R_1(α) R_2(β) R_3(γ)``. Matches
    ``scipy.spatial.transform.Rotation.from_euler(order, angles).as_matrix()``.

    Args:
        angles: ``(α, β, γ)`` in radians, for the axes in ``order``, shape :math:`(..., 3)`.
        order: three axis letters from ``xyz`` (all lower or all upper case), no
            two consecutive letters equal (``"xyx"`` is allowed).

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    if (
        not isinstance(order, str)
        or len(order) != 3
        or not (set(order) <= set("xyz") or set(order) <= set("XYZ"))
        or order[0] == order[1]
        or order[1] == order[2]
    ):
        raise VSLightningError(
            f"geometry.euler_to_matrix: order={order!r}: expected 3 letters from 'xyz' "
            "(lowercase = extrinsic) or 'XYZ' (uppercase = intrinsic), no two consecutive equal"
        )
    ops, a = _prep(angles)
    _check(a, (3,), "angles", "euler_to_matrix")
    mats = [_axis_rotation(ops, order[i].lower(), a[..., i]) for i in range(3)]
    R = mats[0] @ mats[1] @ mats[2] if order.isupper() else mats[2] @ mats[1] @ mats[0]
    return ops.out(R)


def _axis_rotation(ops: Any, axis: str, angle: Any) -> Any:
    c, s = ops.cos(angle), ops.sin(angle)
    o, i = ops.zeros_like(angle), ops.ones_like(angle)
    if axis == "x":
        rows = [[i, o, o], [o, c, -s], [o, s, c]]
    elif axis == "y":
        rows = [[c, o, s], [o, i, o], [-s, o, c]]
    else:
        rows = [[c, -s, o], [s, c, o], [o, o, i]]
    return ops.stack([ops.stack(r) for r in rows], axis=-2)


# -------------------------------------------------------------------- transforms


def make_transform(R: Array, t: Array) -> Array:
    """Assemble rigid transforms from rotations and translations.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.
        t: translations, shape :math:`(..., 3)`; batch shapes broadcast with ``R``'s.

    Returns:
        ``[[R, t], [0, 1]]``, shape :math:`(..., 4, 4)`.
    """
    ops, R, t = _prep(R, t)
    _check(R, (3, 3), "R", "make_transform")
    _check(t, (3,), "t", "make_transform")
    batch = tuple(ops.broadcast_shapes(tuple(R.shape[:-2]), tuple(t.shape[:-1])))
    R = ops.broadcast_to(R, batch + (3, 3))
    t = ops.broadcast_to(t, batch + (3,))
    bottom = ops.broadcast_to(ops.const([[0.0, 0.0, 0.0, 1.0]]), batch + (1, 4))
    T = ops.cat([ops.cat([R, t[..., None]], axis=-1), bottom], axis=-2)
    return ops.out(T)


def invert_transform(T: Array) -> Array:
    """Invert rigid transforms: ``inv(T_a_b) = T_b_a = [[Rᵀ, −Rᵀt], [0, 1]]``.

    Args:
        T: rigid transforms, shape :math:`(..., 4, 4)`.

    Returns:
        Inverse transforms, shape :math:`(..., 4, 4)`.
    """
    ops, T = _prep(T)
    _check(T, (4, 4), "T", "invert_transform")
    Rt = T[..., :3, :3].swapaxes(-1, -2)
    t = -(Rt @ T[..., :3, 3:])[..., 0]
    return make_transform(Rt, t)


def relative_pose(T_w_c: Array, T_w_cs: Array) -> Array:
    """Pose of the desired camera c* in the current camera c.

    Args:
        T_w_c: current camera poses in the world (camera-to-world), shape :math:`(..., 4, 4)`.
        T_w_cs: desired camera poses in the world, shape :math:`(..., 4, 4)`.

    Returns:
        ``T_c_cs = inv(T_w_c) @ T_w_cs`` (maps points in c* to c), shape :math:`(..., 4, 4)`.
    """
    ops, T_w_c, T_w_cs = _prep(T_w_c, T_w_cs)
    _check(T_w_c, (4, 4), "T_w_c", "relative_pose")
    _check(T_w_cs, (4, 4), "T_w_cs", "relative_pose")
    return ops.out(invert_transform(T_w_c) @ T_w_cs)


def se3_exp(xi: Array) -> Array:
    """Exponential map of SE(3): twist ``[v, ω]`` to rigid transform.

    ``R = exp([ω]×)``, ``t = V(ω) v`` with the left Jacobian
    ``V = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²``.

    Args:
        xi: twists ``[vx, vy, vz, wx, wy, wz]`` (linear first), shape :math:`(..., 6)`.

    Returns:
        Rigid transforms, shape :math:`(..., 4, 4)`.
    """
    ops, xi = _prep(xi)
    _check(xi, (6,), "xi", "se3_exp")
    v, w = xi[..., :3], xi[..., 3:]
    R, t2, small, theta, b, K, K2 = _rotmat(ops, w)
    t3 = theta * ops.where(small, ops.ones_like(t2), t2)
    c = ops.where(small, _poly(t2, _X_MINUS_SIN), (theta - ops.sin(theta)) / t3)
    V = ops.eye(3) + b[..., None, None] * K + c[..., None, None] * K2
    t = (V @ v[..., None])[..., 0]
    return make_transform(R, t)


def se3_log(T: Array) -> Array:
    """Logarithm map of SE(3), the inverse of :func:`se3_exp`.

    ``ω = θu(R)`` with ``|θ| in [0, π]``, ``v = V(ω)⁻¹ t`` with
    ``V⁻¹ = I − ½[ω]× + (1 − (θ/2)·cot(θ/2))/θ² [ω]×²``.

    Args:
        T: rigid transforms, shape :math:`(..., 4, 4)`.

    Returns:
        Twists ``[v, ω]`` (linear first), shape :math:`(..., 6)`.
    """
    ops, T = _prep(T)
    _check(T, (4, 4), "T", "se3_log")
    w = matrix_to_axis_angle(T[..., :3, :3])
    t2, small, theta = _angle_parts(ops, w)
    half = theta / 2
    d = ops.where(
        small,
        _poly(t2, _LOG_D),
        (1 - half * ops.cos(half) / ops.sin(half)) / ops.where(small, ops.ones_like(t2), t2),
    )
    K = _hat(ops, w)
    V_inv = ops.eye(3) - 0.5 * K + d[..., None, None] * (K @ K)
    v = (V_inv @ T[..., :3, 3:])[..., 0]
    return ops.out(ops.cat([v, w]))


def integrate_twist(T_w_c: Array, xi: Array, dt: Any = 1.0) -> Array:
    """Move cameras by a constant body-frame twist for a time ``dt``.

    Args:
        T_w_c: camera poses in the world, shape :math:`(..., 4, 4)`.
        xi: twists ``[v, ω]`` in the camera frame (m/s, rad/s), shape :math:`(..., 6)`.
        dt: time step in seconds, a scalar or an array of shape :math:`(...)`.

    Returns:
        ``T_w_c @ se3_exp(xi * dt)``, shape :math:`(..., 4, 4)`.
    """
    ops, T_w_c, xi, dt = _prep(T_w_c, xi, dt)
    _check(T_w_c, (4, 4), "T_w_c", "integrate_twist")
    _check(xi, (6,), "xi", "integrate_twist")
    step = xi * dt if dt.ndim == 0 else xi * dt[..., None]
    return ops.out(T_w_c @ se3_exp(step))


def pose_to_matrix(p: Array) -> Array:
    """Pose vectors to rigid transforms.

    Args:
        p: ``[tx, ty, tz, qw, qx, qy, qz]`` (quaternion of any nonzero norm),
            shape :math:`(..., 7)`.

    Returns:
        Rigid transforms, shape :math:`(..., 4, 4)`.
    """
    ops, p = _prep(p)
    _check(p, (7,), "p", "pose_to_matrix")
    return make_transform(quaternion_to_matrix(p[..., 3:]), p[..., :3])


def matrix_to_pose(T: Array) -> Array:
    """Rigid transforms to pose vectors.

    Args:
        T: rigid transforms, shape :math:`(..., 4, 4)`.

    Returns:
        ``[tx, ty, tz, qw, qx, qy, qz]`` with a unit quaternion, ``qw >= 0``,
        shape :math:`(..., 7)`.
    """
    ops, T = _prep(T)
    _check(T, (4, 4), "T", "matrix_to_pose")
    return ops.out(ops.cat([T[..., :3, 3], matrix_to_quaternion(T[..., :3, :3])]))


def translation_error(T_a: Array, T_b: Array) -> Array:
    """Euclidean distance between translations, ``‖t_a − t_b‖``, in the units of t.

    Args:
        T_a: rigid transforms :math:`(..., 4, 4)` (or :math:`(..., 3, 4)`), or
            translation vectors :math:`(..., 3)`.
        T_b: the same, broadcastable against ``T_a``.

    Returns:
        Distances, shape :math:`(...)`.
    """
    ops, T_a, T_b = _prep(T_a, T_b)

    def trans(x: Any, name: str) -> Any:
        shape = tuple(x.shape)
        if len(shape) >= 2 and shape[-1] == 4 and shape[-2] in (3, 4):
            return x[..., :3, 3]
        if len(shape) >= 1 and shape[-1] == 3:
            return x
        raise VSLightningError(
            f"geometry.translation_error: {name} must have shape (..., 4, 4) or (..., 3), got {shape}"
        )

    d = trans(T_a, "T_a") - trans(T_b, "T_b")
    return ops.out(_safe_sqrt(ops, ops.sum(d * d)))
