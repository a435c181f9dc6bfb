"""SO(3)/SE(3) maths for numpy arrays, with any leading batch shape.

Conventions (the one place they are written down):

- ``T_a_b``: 4×4 rigid transform taking points in frame ``b`` to frame ``a``
  (the pose of ``b`` in ``a``): ``p_a = R_a_b @ p_b + t_a_b``.
- Camera frame: OpenCV (x right, y down, z forward).
- Quaternions ``(w, x, y, z)`` (scalar first, as SAPIEN's ``Pose``; SciPy's ``as_quat()`` is
  scalar last unless ``scalar_first=True``), unit norm, canonical sign ``w >= 0``. Inputs of
  any nonzero norm are normalised; outputs are unit and canonical.
- Pose vector ``[tx, ty, tz, qw, qx, qy, qz]``.
- Twist ``xi = [vx, vy, vz, wx, wy, wz]`` (linear first), expressed in the camera
  (body) frame: ``T_w_c(t + dt) = T_w_c(t) @ se3_exp(xi * dt)``.
- θu: axis-angle vector in radians, ``|θ| in [0, π]`` on output.
- Label of a pair: ``T_c_cs = relative_pose(T_w_c, T_w_cs) = inv(T_w_c) @ T_w_cs``.

Every function takes array-likes of shape ``(..., k)`` / ``(..., k, k)``, float32 or float64
(the promoted floating dtype of the ndarray inputs; anything else becomes float64), and returns
numpy arrays of that dtype. The same maths for torch tensors (differentiable, exportable to
ONNX) is :mod:`vs_lightning.geometry_torch`; this module never imports torch.

Why these are our own formulas and not ``scipy.spatial.transform.Rotation`` calls: the servo
loop runs them every iteration (θu of the estimate, the twist's exponential, the relative pose,
the ONNX estimator's pose solve, the episodes' start poses) and the benchmark writes its
episodes' errors at full precision, so their exact rounding is part of the benchmark's result.
SciPy's conversions agree with them to ~1e-16 but not to the last bit (θu → matrix and Euler
angles → matrix: > 90 % of inputs differ, matrix → θu and angle: about half), and such a
difference carries along an episode into different printed errors. SciPy is the reference they
are tested against (``tests/test_geometry.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = [
    "quaternion_to_matrix",
    "matrix_to_quaternion",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "axis_angle_to_quaternion",
    "euler_to_matrix",
    "rotation_angle",
    "make_transform",
    "invert_transform",
    "relative_pose",
    "se3_exp",
    "integrate_twist",
    "pose_to_matrix",
    "matrix_to_pose",
]


# --------------------------------------------------------------------------- helpers


def float_arrays(*xs: Any) -> tuple:
    """``(dtype, *arrays)``: the inputs as ndarrays of one float dtype (the promoted floating
    dtype of the ndarray inputs, else float64)."""
    for x in xs:
        if type(x).__module__.startswith("torch"):
            raise VSLightningError("vs_lightning.geometry takes numpy arrays; for torch tensors use "
                                   "vs_lightning.geometry_torch")
    arrs = [np.asarray(x) for x in xs]
    floats = [a.dtype for a, x in zip(arrs, xs) if isinstance(x, (np.ndarray, np.generic)) and np.issubdtype(a.dtype, np.floating)]
    dtype = np.result_type(*floats) if floats else np.dtype(np.float64)
    return (dtype, *[a.astype(dtype, copy=False) for a in arrs])


def check_shape(x: Any, tail: tuple, name: str, func: str) -> None:
    """Raise a :class:`VSLightningError` naming ``func`` and ``name`` unless ``x.shape`` ends in ``tail``."""
    shape = tuple(x.shape)
    if len(shape) < len(tail) or shape[len(shape) - len(tail) :] != tail:
        want = ", ".join(["..."] + [str(n) for n in tail])
        raise VSLightningError(f"geometry.{func}: {name} must have shape ({want}), got {shape}")


def _small_threshold(dtype: np.dtype) -> float:
    """θ² below which the Taylor branches are used (θ < 0.01 in float64, 0.2 in float32)."""
    return 1e-4 if dtype == np.float64 else 4e-2


def _poly(t: Any, coeffs: tuple) -> Any:
    """c0 + c1 t + c2 t² + ... (Horner)."""
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = c + t * acc
    return acc


# Taylor coefficients in t = θ² (or s² for asin).
_SIN_X = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880)  # sin θ / θ
_ONE_MINUS_COS = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)  # (1 − cos θ) / θ²
_X_MINUS_SIN = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)  # (θ − sin θ) / θ³
_COS_HALF = (1.0, -1 / 8, 1 / 384, -1 / 46080, 1 / 10321920)  # cos(θ/2)
_SIN_HALF_X = (1 / 2, -1 / 48, 1 / 3840, -1 / 645120, 1 / 185794560)  # sin(θ/2) / θ
_ASIN_X = (1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152, 63 / 2816)  # asin(s) / s, in s²


def _angle_parts(w: np.ndarray) -> tuple:
    """For rotation vectors w (..., 3): (θ², small-angle mask, θ safe for division)."""
    t2 = np.sum(w * w, axis=-1)
    small = t2 < _small_threshold(w.dtype)
    return t2, small, np.sqrt(np.where(small, 1.0, t2))


def _hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices [w]× (..., 3, 3) of vectors w (..., 3)."""
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], axis=-2)


def _canonical(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) flipped to w >= 0."""
    return np.where(q[..., :1] < 0, -q, q)


def _normalize(q: np.ndarray) -> np.ndarray:
    return q / np.sqrt(np.sum(q * q, axis=-1))[..., None]


def _rodrigues(w: np.ndarray) -> tuple:
    """``R = exp([w]×)`` and, for :func:`se3_exp`, ``(t2, small, theta, b, K, K²)``."""
    t2, small, theta = _angle_parts(w)
    a = np.where(small, _poly(t2, _SIN_X), np.sin(theta) / theta)
    half = np.sin(theta / 2)
    b = np.where(small, _poly(t2, _ONE_MINUS_COS), 2 * half * half / np.where(small, 1.0, t2))
    K = _hat(w)
    K2 = K @ K
    R = np.eye(3, dtype=w.dtype) + a[..., None, None] * K + b[..., None, None] * K2
    return R, t2, small, theta, b, K, K2


# ----------------------------------------------------------------------- rotations


def quaternion_to_matrix(q: Any) -> np.ndarray:
    """Rotation matrices of quaternions.

    Args:
        q: quaternions ``(w, x, y, z)`` (scalar first) of any nonzero norm (normalised here),
            shape :math:`(..., 4)`. ``q`` and ``-q`` give the same matrix.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    dtype, q = float_arrays(q)
    check_shape(q, (4,), "q", "quaternion_to_matrix")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2.0 / np.sum(q * q, axis=-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R = np.stack(
        [
            np.stack([1 - s * (yy + zz), s * (xy - wz), s * (xz + wy)], -1),
            np.stack([s * (xy + wz), 1 - s * (xx + zz), s * (yz - wx)], -1),
            np.stack([s * (xz - wy), s * (yz + wx), 1 - s * (xx + yy)], -1),
        ],
        axis=-2,
    )
    return np.asarray(R, dtype)


def matrix_to_quaternion(R: Any) -> np.ndarray:
    """Unit quaternions of rotation matrices, canonical sign.

    Shepperd's method: the quaternion is computed from whichever of ``4w², 4x², 4y², 4z²``
    (read off the diagonal) is largest, so it is accurate for every rotation, angles at or
    near π included (where the sign is then fixed by ``w >= 0``).

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        Unit quaternions ``(w, x, y, z)`` (scalar first) with ``w >= 0``, shape :math:`(..., 4)`.
    """
    dtype, R = float_arrays(R)
    check_shape(R, (3, 3), "R", "matrix_to_quaternion")
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    d = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    q_abs = np.sqrt(np.maximum(d, 0.0))  # 2|w|, 2|x|, 2|y|, 2|z|
    # Row i is 4·q_i·q (up to sign): divide by 2·q_abs_i for the quaternion.
    cand = np.stack(
        [
            np.stack([d[..., 0], m21 - m12, m02 - m20, m10 - m01], -1),
            np.stack([m21 - m12, d[..., 1], m10 + m01, m02 + m20], -1),
            np.stack([m02 - m20, m10 + m01, d[..., 2], m12 + m21], -1),
            np.stack([m10 - m01, m20 + m02, m21 + m12, d[..., 3]], -1),
        ],
        axis=-2,
    )
    # max(q_abs) >= 1 for a rotation; the floor only keeps unused rows finite.
    cand = cand / (2 * np.maximum(q_abs, 0.1))[..., None]
    q = np.take_along_axis(cand, np.argmax(d, axis=-1)[..., None, None], axis=-2)[..., 0, :]
    return np.asarray(_canonical(_normalize(q)), dtype)


def axis_angle_to_quaternion(rotvec: Any) -> np.ndarray:
    """Unit quaternions of axis-angle vectors θu.

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Unit quaternions ``(w, x, y, z)`` (scalar first), canonical sign ``w >= 0`` (so a vector
        with ``|θ| > π`` maps to the same rotation by ``2π − |θ|``), shape :math:`(..., 4)`.
    """
    dtype, r = float_arrays(rotvec)
    check_shape(r, (3,), "rotvec", "axis_angle_to_quaternion")
    t2, small, theta = _angle_parts(r)
    w = np.where(small, _poly(t2, _COS_HALF), np.cos(theta / 2))
    k = np.where(small, _poly(t2, _SIN_HALF_X), np.sin(theta / 2) / theta)
    return np.asarray(_canonical(np.concatenate([w[..., None], k[..., None] * r], axis=-1)), dtype)


def axis_angle_to_matrix(rotvec: Any) -> np.ndarray:
    """Rotation matrices of axis-angle vectors θu (Rodrigues' formula, the SO(3) exponential).

    Args:
        rotvec: θu in radians, shape :math:`(..., 3)`.

    Returns:
        Rotation matrices, shape :math:`(..., 3, 3)`.
    """
    dtype, r = float_arrays(rotvec)
    check_shape(r, (3,), "rotvec", "axis_angle_to_matrix")
    return np.asarray(_rodrigues(r)[0], dtype)


def matrix_to_axis_angle(R: Any) -> np.ndarray:
    """Axis-angle vectors θu of rotation matrices (the SO(3) logarithm).

    Through :func:`matrix_to_quaternion` and ``θ = 2·atan2(|v|, w)``, accurate at θ = 0 and
    near π. At exactly π the sign of ``u`` is arbitrary.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        θu in radians with ``|θ| in [0, π]``, shape :math:`(..., 3)`.
    """
    dtype, R = float_arrays(R)
    check_shape(R, (3, 3), "R", "matrix_to_axis_angle")
    q = _canonical(_normalize(matrix_to_quaternion(R)))  # normalised again: part of its rounding
    w, v = q[..., 0], q[..., 1:]
    n2 = np.sum(v * v, axis=-1)  # sin²(θ/2)
    small = n2 < _small_threshold(dtype)
    n = np.sqrt(np.where(small, 1.0, n2))
    # θ / sin(θ/2): 2·atan2(n, w)/n, or 2·asin(n)/n as a series near θ = 0.
    ratio = np.where(small, 2 * _poly(n2, _ASIN_X), 2 * np.arctan2(n, w) / n)
    return np.asarray(ratio[..., None] * v, dtype)


def rotation_angle(R: Any) -> np.ndarray:
    """Rotation angles of rotation matrices, ``atan2(‖vee(R − Rᵀ)‖, tr R − 1)``.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.

    Returns:
        Angles in radians in ``[0, π]``, shape :math:`(...)` (0-d for one matrix).
    """
    dtype, R = float_arrays(R)
    check_shape(R, (3, 3), "R", "rotation_angle")
    ax = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sqrt(np.sum(ax * ax, axis=-1))  # 2 sin θ
    c = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1  # 2 cos θ
    return np.asarray(np.arctan2(s, c), dtype)


def euler_to_matrix(angles: Any, order: str = "xyz") -> np.ndarray:
    """Rotation matrices from Euler angles, with SciPy's order convention.

    Lowercase ``order`` (``"xyz"``) means extrinsic rotations about the fixed axes,
    ``R = R_3(γ) R_2(β) R_1(α)``; uppercase (``"XYZ"``) means intrinsic rotations
    about the moving axes, ``R = R_1(α) R_2(β) R_3(γ)``: the same rotation as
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
    dtype, a = float_arrays(angles)
    check_shape(a, (3,), "angles", "euler_to_matrix")
    mats = [_axis_rotation(order[i].lower(), a[..., i]) for i in range(3)]
    R = mats[0] @ mats[1] @ mats[2] if order.isupper() else mats[2] @ mats[1] @ mats[0]
    return np.asarray(R, dtype)


def _axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, i = np.zeros_like(angle), np.ones_like(angle)
    if axis == "x":
        rows = [[i, o, o], [o, c, -s], [o, s, c]]
    elif axis == "y":
        rows = [[c, o, s], [o, i, o], [-s, o, c]]
    else:
        rows = [[c, -s, o], [s, c, o], [o, o, i]]
    return np.stack([np.stack(r, -1) for r in rows], axis=-2)


# -------------------------------------------------------------------- transforms


def make_transform(R: Any, t: Any) -> np.ndarray:
    """Rigid transforms ``[[R, t], [0, 1]]`` from rotations and translations.

    Args:
        R: rotation matrices, shape :math:`(..., 3, 3)`.
        t: translations, shape :math:`(..., 3)`; batch shapes broadcast with ``R``'s.

    Returns:
        ``T_a_b`` with ``R_a_b = R``, ``t_a_b = t``, shape :math:`(..., 4, 4)`.
    """
    dtype, R, t = float_arrays(R, t)
    check_shape(R, (3, 3), "R", "make_transform")
    check_shape(t, (3,), "t", "make_transform")
    T = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4), dtype)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_transform(T: Any) -> np.ndarray:
    """Inverse rigid transforms: ``inv(T_a_b) = T_b_a = [[Rᵀ, −Rᵀt], [0, 1]]``.

    Args:
        T: rigid transforms, shape :math:`(..., 4, 4)`.

    Returns:
        Inverse transforms, shape :math:`(..., 4, 4)`.
    """
    dtype, T = float_arrays(T)
    check_shape(T, (4, 4), "T", "invert_transform")
    Rt = T[..., :3, :3].swapaxes(-1, -2)
    return make_transform(Rt, -(Rt @ T[..., :3, 3:])[..., 0])


def relative_pose(T_w_c: Any, T_w_cs: Any) -> np.ndarray:
    """Pose of the desired camera c* in the current camera c.

    Args:
        T_w_c: current camera poses in the world (camera-to-world, OpenCV camera frame),
            shape :math:`(..., 4, 4)`.
        T_w_cs: desired camera poses in the world, shape :math:`(..., 4, 4)`.

    Returns:
        ``T_c_cs = inv(T_w_c) @ T_w_cs`` (maps points in c* to c), shape :math:`(..., 4, 4)`.
    """
    dtype, T_w_c, T_w_cs = float_arrays(T_w_c, T_w_cs)
    check_shape(T_w_c, (4, 4), "T_w_c", "relative_pose")
    check_shape(T_w_cs, (4, 4), "T_w_cs", "relative_pose")
    return np.asarray(invert_transform(T_w_c) @ T_w_cs, dtype)


def se3_exp(xi: Any) -> np.ndarray:
    """Exponential map of SE(3): twists to rigid transforms.

    ``R = exp([ω]×)``, ``t = V(ω) v`` with the left Jacobian
    ``V = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²`` (Taylor series near θ = 0).

    Args:
        xi: twists ``[vx, vy, vz, wx, wy, wz]`` (linear first, ω as θu in radians) in the body
            (camera) frame, shape :math:`(..., 6)`.

    Returns:
        Rigid transforms ``T_c_c'`` (the moved frame c' in the frame c), shape :math:`(..., 4, 4)`.
    """
    dtype, xi = float_arrays(xi)
    check_shape(xi, (6,), "xi", "se3_exp")
    v, w = xi[..., :3], xi[..., 3:]
    R, t2, small, theta, b, K, K2 = _rodrigues(w)
    t3 = theta * np.where(small, 1.0, t2)
    c = np.where(small, _poly(t2, _X_MINUS_SIN), (theta - np.sin(theta)) / t3)
    V = np.eye(3, dtype=dtype) + b[..., None, None] * K + c[..., None, None] * K2
    return make_transform(R, (V @ v[..., None])[..., 0])


def integrate_twist(T_w_c: Any, xi: Any, dt: Any = 1.0) -> np.ndarray:
    """Move cameras by a constant body-frame twist for a time ``dt``.

    Args:
        T_w_c: camera poses in the world (OpenCV camera frame), shape :math:`(..., 4, 4)`.
        xi: twists ``[v, ω]`` (linear first) in the camera frame (m/s, rad/s), shape :math:`(..., 6)`.
        dt: time step in seconds, a scalar or an array of shape :math:`(...)`.

    Returns:
        ``T_w_c @ se3_exp(xi * dt)``, shape :math:`(..., 4, 4)`.
    """
    dtype, T_w_c, xi, dt = float_arrays(T_w_c, xi, dt)
    check_shape(T_w_c, (4, 4), "T_w_c", "integrate_twist")
    check_shape(xi, (6,), "xi", "integrate_twist")
    step = xi * dt if dt.ndim == 0 else xi * dt[..., None]
    return np.asarray(T_w_c @ se3_exp(step), dtype)


def pose_to_matrix(p: Any) -> np.ndarray:
    """Rigid transforms of pose vectors.

    Args:
        p: ``[tx, ty, tz, qw, qx, qy, qz]`` (quaternion scalar first, any nonzero norm),
            shape :math:`(..., 7)`.

    Returns:
        Rigid transforms, shape :math:`(..., 4, 4)`.
    """
    dtype, p = float_arrays(p)
    check_shape(p, (7,), "p", "pose_to_matrix")
    return make_transform(quaternion_to_matrix(p[..., 3:]), p[..., :3])


def matrix_to_pose(T: Any) -> np.ndarray:
    """Pose vectors of rigid transforms.

    Args:
        T: rigid transforms, shape :math:`(..., 4, 4)`.

    Returns:
        ``[tx, ty, tz, qw, qx, qy, qz]`` with a unit quaternion (scalar first), ``qw >= 0``,
        shape :math:`(..., 7)`.
    """
    dtype, T = float_arrays(T)
    check_shape(T, (4, 4), "T", "matrix_to_pose")
    return np.concatenate([T[..., :3, 3], matrix_to_quaternion(T[..., :3, :3])], axis=-1)
