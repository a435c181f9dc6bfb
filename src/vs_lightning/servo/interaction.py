"""Interaction matrices of image features (Chaumette & Hutchinson 2006; Collewet & Marchand 2011).

``ṡ = L ξ`` for a camera twist ``ξ = [v, ω]`` in the current OpenCV camera frame. Shared by the
point features of ``flow_ibvs`` and the luminance feature of ``photometric``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["point_interaction_matrix", "luminance_interaction_matrix"]


def point_interaction_matrix(x: np.ndarray, y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Interaction matrices of normalised image points.

    Args:
        x, y: (N,) normalised coordinates ``((u − cx)/fx, (v − cy)/fy)``.
        Z: (N,) depths (m) of the points in the camera frame.

    Returns:
        (N, 2, 6): rows ``L_x = [−1/Z, 0, x/Z, xy, −(1+x²), y]`` and
        ``L_y = [0, −1/Z, y/Z, 1+y², −xy, −x]`` (twist order ``[v, ω]``).
    """
    x, y, iz = np.asarray(x, np.float64), np.asarray(y, np.float64), 1.0 / np.asarray(Z, np.float64)
    zero = np.zeros_like(x)
    Lx = np.stack([-iz, zero, x * iz, x * y, -(1 + x * x), y], axis=-1)
    Ly = np.stack([zero, -iz, y * iz, 1 + y * y, -x * y, -x], axis=-1)
    return np.stack([Lx, Ly], axis=-2)


def luminance_interaction_matrix(Ix: np.ndarray, Iy: np.ndarray, x: np.ndarray, y: np.ndarray,
                                 Z: np.ndarray) -> np.ndarray:
    """Collewet & Marchand's ``L_I = −(∇I_x L_x + ∇I_y L_y)``, (N, 6).

    ``Ix, Iy`` are the image gradients w.r.t. the *normalised* coordinates (i.e. ``fx ∂I/∂u``,
    ``fy ∂I/∂v``); ``x, y, Z`` as in :func:`point_interaction_matrix`.
    """
    L = point_interaction_matrix(x, y, Z)
    return -(np.asarray(Ix, np.float64)[:, None] * L[:, 0] + np.asarray(Iy, np.float64)[:, None] * L[:, 1])
