"""The pinhole camera: intrinsics, projection and the one back-projection.

Pixel convention (OpenCV's): pixel ``(u, v)`` has its centre at integer coordinates, ``u``
to the right, ``v`` down; points are in the OpenCV camera frame (x right, y down, z forward).
A W×H image with a centred optical axis has its principal point at ``((W − 1)/2, (H − 1)/2)``.

::

    K = [[fx, 0, cx],        u = fx · x / z + cx        (project_points)
         [0, fy, cy],        x̄ = (u − cx) / fx          (normalize_pixels, x̄ = x / z)
         [0,  0,  1]]        x = (u − cx) / fx · z      (backproject_pixels)

The module-level functions take numpy arrays or torch tensors (differentiable) with a
camera matrix ``K (..., 3, 3)`` whose leading shape broadcasts with the points' (e.g.
``K[:, None, None]`` of shape (B, 1, 1, 3, 3) for points (B, h, w, 3)), and return the
inputs' array type; :class:`PinholeCamera`'s methods are the same maths in numpy float64.
:func:`point_interaction_matrix` is the first-order motion of normalised image points under
a camera twist, the one formula behind the image-based controllers and the rigid-flow network.
This module never imports torch: a tensor can only exist if the caller imported it.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import check_shape, float_arrays

__all__ = ["PinholeCamera", "SEVEN_SCENES_CAMERA", "INTRINSICS_KEYS", "project_points", "normalize_pixels",
           "backproject_pixels", "point_interaction_matrix"]

Array = Any  # numpy.ndarray | torch.Tensor

INTRINSICS_KEYS = ("fx", "fy", "cx", "cy", "width", "height")


# --------------------------------------------------------------------------- numpy or torch


class _NumpyOps:
    """The few array operations of this module whose numpy and torch spellings differ."""

    def __init__(self, dtype: np.dtype) -> None:
        self.dtype = dtype

    zeros_like = staticmethod(np.zeros_like)

    def stack(self, xs: list, axis: int = -1) -> np.ndarray:
        """Stack arrays, broadcasting them together first."""
        return np.stack(xs if len({x.shape for x in xs}) == 1 else np.broadcast_arrays(*xs), axis=axis)

    def out(self, x: Any) -> np.ndarray:
        return np.asarray(x, dtype=self.dtype)


class _TorchOps:
    """The same for torch."""

    def __init__(self, torch: Any) -> None:
        self.t = torch
        self.zeros_like = torch.zeros_like

    def stack(self, xs: list, axis: int = -1) -> Any:
        return self.t.stack(xs if len({tuple(x.shape) for x in xs}) == 1 else self.t.broadcast_tensors(*xs), dim=axis)

    def out(self, x: Any) -> Any:
        return x


def _prep(*xs: Any) -> tuple:
    """``(ops, *inputs)``: the backend of the inputs and the inputs in one float dtype.

    Any torch tensor among the inputs selects torch (dtype: the promoted floating dtype of the
    tensors, else torch's default; device: the first tensor's; other inputs are converted to
    it); otherwise numpy (dtype: the promoted floating dtype of the ndarray inputs, else float64).
    """
    torch = sys.modules.get("torch")
    tensors = [x for x in xs if torch is not None and isinstance(x, torch.Tensor)]
    if tensors:
        floats = [x.dtype for x in tensors if x.is_floating_point()]
        dtype = floats[0] if floats else torch.get_default_dtype()
        for d in floats[1:]:
            dtype = torch.promote_types(dtype, d)
        device = tensors[0].device
        conv = [
            x.to(dtype) if isinstance(x, torch.Tensor) else torch.as_tensor(np.array(x, order="C"), dtype=dtype, device=device)
            for x in xs
        ]
        return (_TorchOps(torch), *conv)
    dtype, *arrs = float_arrays(*xs)
    return (_NumpyOps(dtype), *arrs)


# --------------------------------------------------------------------------- functions


def _entries(K: Array) -> tuple:
    """``fx, fy, cx, cy`` of ``K (..., 3, 3)``, each of shape (...)."""
    return K[..., 0, 0], K[..., 1, 1], K[..., 0, 2], K[..., 1, 2]


def project_points(points: Array, K: Array) -> Array:
    """Pixels of camera-frame points: ``u = fx·x/z + cx``, ``v = fy·y/z + cy``.

    Args:
        points: (..., 3) points in the OpenCV camera frame (z > 0 in front of the camera).
        K: (..., 3, 3) camera matrix, leading shape broadcastable with the points'.

    Returns:
        (..., 2) pixel coordinates ``(u, v)`` (inf / nan where z = 0: mask before projecting).
    """
    ops, points, K = _prep(points, K)
    check_shape(points, (3,), "points", "project_points")
    check_shape(K, (3, 3), "K", "project_points")
    fx, fy, cx, cy = _entries(K)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return ops.out(ops.stack([fx * x / z + cx, fy * y / z + cy]))


def normalize_pixels(uv: Array, K: Array) -> Array:
    """Normalised image coordinates ``((u − cx)/fx, (v − cy)/fy)`` (= ``(x/z, y/z)``) of pixels.

    Args:
        uv: (..., 2) pixel coordinates.
        K: (..., 3, 3) camera matrix, leading shape broadcastable with the pixels'.

    Returns:
        (..., 2) normalised coordinates.
    """
    ops, uv, K = _prep(uv, K)
    check_shape(uv, (2,), "uv", "normalize_pixels")
    check_shape(K, (3, 3), "K", "normalize_pixels")
    fx, fy, cx, cy = _entries(K)
    return ops.out(ops.stack([(uv[..., 0] - cx) / fx, (uv[..., 1] - cy) / fy]))


def backproject_pixels(uv: Array, depth: Array, K: Array) -> Array:
    """Camera-frame points seen at pixels ``uv`` with depth ``z`` along the optical axis:
    ``x = (u − cx)/fx · z``, ``y = (v − cy)/fy · z`` (the project's one back-projection).

    Args:
        uv: (..., 2) pixel coordinates.
        depth: (...) depth in metres (z, not the distance along the ray).
        K: (..., 3, 3) camera matrix, leading shape broadcastable with the pixels'.

    Returns:
        (..., 3) points in the OpenCV camera frame (the origin where depth is 0).
    """
    ops, uv, depth, K = _prep(uv, depth, K)
    check_shape(uv, (2,), "uv", "backproject_pixels")
    check_shape(K, (3, 3), "K", "backproject_pixels")
    fx, fy, cx, cy = _entries(K)
    x = (uv[..., 0] - cx) / fx * depth
    y = (uv[..., 1] - cy) / fy * depth
    return ops.out(ops.stack([x, y, depth]))


def point_interaction_matrix(x: Array, y: Array, rho: Array) -> Array:
    """Interaction matrices of normalised image points (Chaumette & Hutchinson 2006).

    For a camera twist ``ξ = [v, ω]`` (linear first) in the OpenCV camera frame, the point's
    normalised coordinates move by ``(ẋ, ẏ) = L ξ`` with::

        L = [[−ρ,  0, ρx,    xy, −(1+x²),  y],
             [ 0, −ρ, ρy, 1+y²,     −xy, −x]]

    (ρ = 1/Z, the inverse depth: ρ = 0 is a point at infinity). For the motion of the desired
    camera seen from the current one, ``ξ = (t, θu)`` of ``T_c_cs``, ``L ξ`` is the first-order
    displacement of the point from its current to its desired position.

    Args:
        x, y: normalised coordinates ``((u − cx)/fx, (v − cy)/fy)``, shape :math:`(...)`.
        rho: inverse depths (1/m) of the points in the camera frame, shape :math:`(...)`; the
            three shapes broadcast together.

    Returns:
        (..., 2, 6) matrices (rows ``ẋ``, ``ẏ``), the inputs' array type.
    """
    ops, x, y, rho = _prep(x, y, rho)
    zero = ops.zeros_like(rho)
    row_x = ops.stack([-rho, zero, rho * x, x * y, -(1 + x * x), y])
    row_y = ops.stack([zero, -rho, rho * y, 1 + y * y, -x * y, -x])
    return ops.out(ops.stack([row_x, row_y], axis=-2))


# --------------------------------------------------------------------------- the camera type


def _finite_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value)


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera: image size (pixels), intrinsics (pixels), clipping distances (metres).

    Args:
        width, height: image size in pixels (≥ 2).
        fx, fy: focal lengths in pixels (> 0).
        cx, cy: principal point in pixels (OpenCV convention: pixel centres at integers).
        near, far: clipping distances in metres, ``0 < near < far`` (used by the renderer).
        fovy_deg_exact: the vertical field of view :meth:`from_fov` was given, kept so that
            :attr:`fovy_deg` returns exactly that angle (not its round trip through ``fy``);
            ``None``: derived from ``fy``. Not compared.

    Build with :meth:`from_fov` (the renderer's square-pixel, centred camera) or
    :meth:`from_mapping` (an ``intrinsics.json`` / a config's ``intrinsics``).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.01
    far: float = 100.0
    fovy_deg_exact: float | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not all(isinstance(v, (int, np.integer)) for v in (self.width, self.height)) \
                or self.width < 2 or self.height < 2:
            raise VSLightningError(f"camera size must be at least 2×2 pixels (integers), "
                                   f"got {self.width}×{self.height}")
        if not (_finite_number(self.fx) and _finite_number(self.fy) and self.fx > 0 and self.fy > 0):
            raise VSLightningError(f"camera focal lengths must be finite and > 0, got fx={self.fx}, fy={self.fy}")
        if not (_finite_number(self.cx) and _finite_number(self.cy)):
            raise VSLightningError(f"camera principal point must be finite, got cx={self.cx}, cy={self.cy}")
        if not (_finite_number(self.near) and _finite_number(self.far) and 0 < self.near < self.far):
            raise VSLightningError(f"camera clipping must satisfy 0 < near < far, got near={self.near}, far={self.far}")

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_fov(cls, width: int, height: int, fovy_deg: float = 60.0, near: float = 0.01,
                 far: float = 100.0) -> "PinholeCamera":
        """Square pixels (``fx = fy = 0.5·height / tan(fovy/2)``) and a centred principal point
        ``((width − 1)/2, (height − 1)/2)``: the camera SAPIEN renders with a vertical field of
        view ``fovy_deg`` (degrees, in (1, 179)). (SAPIEN itself reports ``cx = W/2``: it puts
        pixel centres at ``i + 0.5``; this is the same camera in OpenCV's convention.)"""
        if not (_finite_number(fovy_deg) and 1.0 < fovy_deg < 179.0):
            raise VSLightningError(f"camera fovy_deg must be in (1, 179) degrees, got {fovy_deg}")
        f = 0.5 * height / math.tan(0.5 * math.radians(fovy_deg))
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0, near, far, fovy_deg_exact=fovy_deg)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None, base: "PinholeCamera | None" = None,
                     source: str = "intrinsics") -> "PinholeCamera":
        """Build from a mapping with keys fx, fy, cx, cy, width, height (a DictConfig works too);
        missing keys come from ``base`` (default :data:`SEVEN_SCENES_CAMERA`), and so do the
        clipping distances. Errors name ``source``."""
        base = SEVEN_SCENES_CAMERA if base is None else base
        if values is None:
            return base
        if not isinstance(values, Mapping):
            try:  # OmegaConf DictConfig and friends
                values = dict(values)  # type: ignore[arg-type]
            except Exception:  # noqa: BLE001
                raise VSLightningError(
                    f"{source}: expected a mapping with keys fx, fy, cx, cy, width, height; "
                    f"got {type(values).__name__}") from None
        unknown = set(values) - set(INTRINSICS_KEYS)
        if unknown:
            raise VSLightningError(
                f"{source}: unknown intrinsics keys {sorted(unknown)}; "
                "expected only fx, fy, cx, cy, width, height")
        merged: dict[str, Any] = {key: getattr(base, key) for key in INTRINSICS_KEYS}
        try:
            for key, value in values.items():
                merged[key] = float(value) if key in ("fx", "fy", "cx", "cy") else int(value)
        except (TypeError, ValueError):
            raise VSLightningError(
                f"{source}: intrinsics values must be numbers; got {dict(values)}") from None
        shown = ", ".join(f"{k}={merged[k]}" for k in INTRINSICS_KEYS)
        if not (merged["fx"] > 0 and merged["fy"] > 0 and merged["width"] > 0 and merged["height"] > 0
                and all(math.isfinite(merged[k]) for k in ("fx", "fy", "cx", "cy"))):
            raise VSLightningError(
                f"{source}: expected finite fx, fy > 0 and width, height > 0; got {shown}")
        try:
            return cls(**merged, near=base.near, far=base.far)
        except VSLightningError as exc:
            raise VSLightningError(f"{source}: {exc}") from None

    def to_mapping(self) -> dict[str, float | int]:
        """``{fx, fy, cx, cy, width, height}`` (the ``intrinsics.json`` keys, in that order)."""
        return {key: getattr(self, key) for key in INTRINSICS_KEYS}

    # ------------------------------------------------------------------ properties

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the usual name
        """3×3 camera matrix (float64)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view in degrees (the one :meth:`from_fov` was given, else from ``fy``)."""
        if self.fovy_deg_exact is not None:
            return float(self.fovy_deg_exact)
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))

    @property
    def focal(self) -> float:
        """Focal length in pixels, ``fy`` (= ``fx`` for the square-pixel render camera)."""
        return self.fy

    @property
    def is_square_centred(self) -> bool:
        """Square pixels and the principal point at the image centre (what SAPIEN renders)."""
        return (math.isclose(self.fx, self.fy, rel_tol=1e-9)
                and math.isclose(self.cx, (self.width - 1) / 2.0, rel_tol=0.0, abs_tol=1e-6)
                and math.isclose(self.cy, (self.height - 1) / 2.0, rel_tol=0.0, abs_tol=1e-6))

    # ------------------------------------------------------------------ resizing

    def resize(self, width: int, height: int) -> "PinholeCamera":
        """The camera of this camera's image resized to ``width × height`` (``cv2.resize``'s
        pixel-centre convention: ``x' = (x + 0.5)·s − 0.5``, ``s`` = new / old size)."""
        w, h = int(width), int(height)
        sx, sy = w / self.width, h / self.height
        return PinholeCamera(w, h, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                             (self.cy + 0.5) * sy - 0.5, self.near, self.far)

    # ------------------------------------------------------------------ maths (numpy float64)

    def project(self, points_c: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points → (..., 2) pixels (:func:`project_points`)."""
        return project_points(np.asarray(points_c, dtype=np.float64), self.K)

    def normalize(self, uv: np.ndarray) -> np.ndarray:
        """(..., 2) pixels → (..., 2) normalised coordinates (:func:`normalize_pixels`)."""
        return normalize_pixels(np.asarray(uv, dtype=np.float64), self.K)

    def backproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(..., 2) pixels with (...) depths in metres → (..., 3) camera-frame points
        (:func:`backproject_pixels`)."""
        return backproject_pixels(np.asarray(uv, dtype=np.float64), np.asarray(depth, dtype=np.float64), self.K)

    def backproject_depth(self, depth: np.ndarray) -> np.ndarray:
        """A depth map (H, W) in metres (z along the optical axis; 0 = no surface) → (H, W, 3)
        camera-frame points of every pixel (the origin where depth is 0)."""
        depth = np.asarray(depth, dtype=np.float64)
        if depth.ndim != 2:
            raise VSLightningError(f"backproject_depth: depth must have shape (H, W), got {depth.shape}")
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        return self.backproject(np.stack([u, v], axis=-1), depth)


#: Microsoft 7-Scenes' Kinect camera (640×480, fx = fy = 585, principal point (320, 240)): the
#: intrinsics of a 7-Scenes folder without ``intrinsics.json``
SEVEN_SCENES_CAMERA = PinholeCamera(640, 480, 585.0, 585.0, 320.0, 240.0)
