"""Interaction matrix of the luminance feature (Collewet & Marchand 2011).

``İ = L_I ξ`` for a camera twist ``ξ = [v, ω]`` in the current OpenCV camera frame. Built on the
point interaction matrix, :func:`vs_lightning.camera.point_interaction_matrix` (also used by the
point features of ``flow_ibvs`` and by the rigid-flow network).
"""
from __future__ import annotations

import numpy as np

from vs_lightning.camera import point_interaction_matrix

__all__ = ["luminance_interaction_matrix"]


def luminance_interaction_matrix(Ix: np.ndarray, Iy: np.ndarray, x: np.ndarray, y: np.ndarray,
                                 Z: np.ndarray) -> np.ndarray:
    """Collewet & Marchand's ``L_I = −(∇I_x L_x + ∇I_y L_y)``, (N, 6) float64.

    Args:
        Ix, Iy: (N,) image gradients w.r.t. the *normalised* coordinates (i.e. ``fx ∂I/∂u``,
            ``fy ∂I/∂v``).
        x, y: (N,) normalised coordinates ``((u − cx)/fx, (v − cy)/fy)``.
        Z: (N,) depths (m) of the points in the camera frame.
    """
    x, y, rho = np.asarray(x, np.float64), np.asarray(y, np.float64), 1.0 / np.asarray(Z, np.float64)
    L = point_interaction_matrix(x, y, rho)
    return -(np.asarray(Ix, np.float64)[:, None] * L[:, 0] + np.asarray(Iy, np.float64)[:, None] * L[:, 1])
