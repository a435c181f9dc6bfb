"""Control laws: how a measured error becomes a camera twist.

PBVS with s = (c*t_c, θu) (Chaumette & Hutchinson 2006), written with the network's label
``T_c_cs = (R, t)`` (the desired camera seen from the current one)::

    v = λ t          ω = λ θu(R)

in the current camera frame. The camera centre then moves on a straight line towards the
goal and both errors decay as (1 − λ)^k per iteration.
"""
from __future__ import annotations

import numpy as np


def pbvs_twist(T_c_cs: np.ndarray, gain: float, max_step_m: float | None = None,
               max_step_deg: float | None = None) -> tuple[np.ndarray, float, float]:
    """PBVS twist from the relative pose of the desired camera.

    Args:
        T_c_cs: (4, 4) desired camera pose in the current camera frame (OpenCV frames).
        gain: λ, the fraction of the error corrected per iteration.
        max_step_m, max_step_deg: optional saturation of the step (keeps large, wrong estimates
            from throwing the camera out of the scene); the direction is kept.

    Returns:
        twist (6,) ``[v, ω]`` per iteration, translation error ‖t‖ (m), rotation error (deg).
    """
    from vs_lightning.geometry import matrix_to_axis_angle

    T = np.asarray(T_c_cs, dtype=np.float64)
    t = T[:3, 3]
    theta_u = matrix_to_axis_angle(T[:3, :3])
    t_err, r_err = float(np.linalg.norm(t)), float(np.degrees(np.linalg.norm(theta_u)))
    v, w = gain * t, gain * theta_u
    if max_step_m is not None and np.linalg.norm(v) > max_step_m:
        v = v * (max_step_m / np.linalg.norm(v))
    if max_step_deg is not None and np.degrees(np.linalg.norm(w)) > max_step_deg:
        w = w * (np.radians(max_step_deg) / np.linalg.norm(w))
    return np.concatenate([v, w]), t_err, r_err


def levenberg_marquardt_twist(error: np.ndarray, L: np.ndarray, gain: float, mu: float) -> np.ndarray:
    """LM-style image-based law ``v = −λ (H + μ diag(H))⁻¹ Lᵀ e`` with ``H = LᵀL``.

    Args:
        error: (N,) feature error s − s*.
        L: (N, 6) interaction matrix of the features (camera frame).
        gain: λ.
        mu: damping (μ → 0: Gauss–Newton; large μ: gradient descent).

    Returns:
        (6,) twist ``[v, ω]``.
    """
    H = L.T @ L
    A = H + mu * np.diag(np.diag(H))
    return -gain * np.linalg.solve(A + 1e-12 * np.eye(6), L.T @ error)
