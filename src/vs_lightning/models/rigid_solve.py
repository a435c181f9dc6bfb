"""The rigid network's pose solve in float64 numpy: maps → ``ξ`` rows → one pose.

``FlowNetCRigidPose`` (:mod:`vs_lightning.models.rigid`) predicts, per cell of its 1/4 grid, a
flow, an inverse depth and a confidence; its pose is the damped weighted least-squares motion
that explains the flow (+ Gauss–Newton on the exact rigid flow), and, for a symmetric network,
the average of both image orders. Inference runs that solve here (not in the graph): a 6×6
solve is one LAPACK call in numpy but hundreds of tiny nodes in ONNX, which has no
linear-algebra ops; every backend (torch, ONNX, int8) hands its maps to the same function.
Checked against the network's own torch solve at export (:mod:`vs_lightning.models.onnx_estimator`).

Frames: ``ξ = (t, θu)`` of ``T_ab`` (image B's camera in image A's frame, OpenCV, metres and
radians); row 0 is (current, desired), row 1 (desired, current). Poses ``(7,)`` are
``[t, q wxyz unit, w >= 0]``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vs_lightning.geometry import axis_angle_to_quaternion

__all__ = ["solver_settings", "rigid_xi_numpy", "rigid_pose_numpy", "average_rows", "pose_from_rows", "pose_of_xi",
           "rotation_matrices"]


def solver_settings(net) -> dict[str, Any]:
    """The solve's settings of a rigid network ``net`` (a ``FlowNetCRigidPose``): ``grid_uv``
    ``(2, h, w)`` float64 (cell centres, input pixels from the principal point), ``focal``
    (input pixels), ``cell`` ``(cell_v, cell_u)``, ``damping``, ``gn_iterations`` and ``symmetric`` — what :func:`rigid_xi_numpy` takes, and what the ONNX cache records."""
    return {"grid_uv": net.grid_uv[0].detach().cpu().numpy().astype(np.float64), "focal": float(net.focal.detach()),
            "cell": list(net.cell), "damping": net.damping, "gn_iterations": net.gn_iterations,
            "symmetric": net.symmetric}


# Written for B = 2 rows of 768 cells: a servo iteration calls it once, so the cost is numpy's
# per-call overhead more than arithmetic (the generic batched geometry helpers cost ≈ 1 ms here).
def _point_flow(xy1, rho, xi):
    """``rigid.rigid_point_flow``: exact displacement ``(B, N, 2)`` of the points ``xy1 (N, 3)``
    (normalised ``x, y, 1``) seen from ``T_c_cs = (R(θu), t)``, ``xi (B, 6)``, ``rho (B, N)``."""
    P = xy1[None] - rho[..., None] * xi[:, None, :3]
    Ps = P @ rotation_matrices(xi[:, 3:])  # (Rᵀ p)ᵀ = pᵀ R
    zs = np.maximum(Ps[..., 2:], 1e-3)
    return Ps[..., :2] / zs - xy1[None, :, :2]


def rigid_pose_numpy(flow, inv_depth, confidence, *, symmetric, **solver) -> np.ndarray:
    """``FlowNetCRigidPose.solve`` + ``pose_from_features``'s symmetric average in float64 numpy:
    maps ``(B, ·, h, w)`` (B = 2 rows (current, desired), (desired, current) when ``symmetric``)
    → pose ``(7,)`` ``[t, unit q wxyz, w >= 0]``. Checked against the network at export."""
    return pose_from_rows(rigid_xi_numpy(flow, inv_depth, confidence, **solver), symmetric)


def rigid_xi_numpy(flow, inv_depth, confidence, *, grid_uv, focal, cell, damping, gn_iterations) -> np.ndarray:
    """``FlowNetCRigidPose.solve`` in float64 numpy: maps ``(B, ·, h, w)`` → ``ξ = (t, θu) (B, 6)``
    of each row's ``T_ab`` (image A's camera to image B's)."""
    flow, rho, wgt = (np.asarray(a, np.float64) for a in (flow, inv_depth, confidence))
    B = flow.shape[0]
    x, y = (np.asarray(grid_uv, np.float64) / focal).reshape(2, -1)
    xy1 = np.stack([x, y, np.ones_like(x)], axis=-1)  # (N, 3)
    scale = np.array([cell[1], cell[0]], np.float64) / focal  # (x, y) normalised units per cell of flow
    obs = flow.reshape(B, 2, -1).transpose(0, 2, 1) * scale  # (B, N, 2)
    rho = rho.reshape(B, -1)
    wgt = wgt.reshape(B, -1)
    wgt = wgt / np.maximum(wgt.mean(axis=1, keepdims=True), 1e-6)
    # the interaction matrices of every cell (camera.point_interaction_matrix), rows u, v: (B, N, 2, 6)
    L = np.zeros((B, x.size, 2, 6))
    L[:, :, 0, 0] = L[:, :, 1, 1] = -rho
    L[:, :, 0, 2], L[:, :, 1, 2] = rho * x, rho * y
    L[:, :, 0, 3], L[:, :, 1, 4] = x * y, -x * y
    L[:, :, 0, 4], L[:, :, 1, 3] = -(1 + x * x), 1 + y * y
    L[:, :, 0, 5], L[:, :, 1, 5] = y, -x
    L = L.reshape(B, -1, 6)
    obs = obs.reshape(B, -1)
    eye = np.eye(6)

    def damped(w):  # Σ w LᵀL + μ·mean(diag)·I, as one matrix product
        Lw = L * np.repeat(w, 2, axis=1)[..., None]
        A = Lw.transpose(0, 2, 1) @ L
        mu = damping * np.trace(A, axis1=1, axis2=2) / 6.0 + 1e-9
        return A + mu[:, None, None] * eye, Lw

    A, Lw = damped(wgt)
    xi = np.linalg.solve(A, (Lw.transpose(0, 2, 1) @ obs[..., None]))[..., 0]
    for _ in range(int(gn_iterations)):
        r = obs - _point_flow(xy1, rho, xi).reshape(B, -1)
        xi = xi + np.linalg.solve(A, (Lw.transpose(0, 2, 1) @ r[..., None]))[..., 0]
    return xi


def rotation_matrices(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: axis-angle ``w (B, 3)`` (rad) → ``(B, 3, 3)``, series-exact near 0."""
    th2 = np.einsum("bi,bi->b", w, w)
    th = np.sqrt(th2)
    small = th2 < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)  # sin θ / θ
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))  # (1 − cos θ) / θ²
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def average_rows(xi: np.ndarray, symmetric: bool) -> np.ndarray:
    """``ξ (6,)`` of ``T_c_cs`` from the rows ``ξ (B, 6)`` of the rigid solve: row 0 alone, or
    (``symmetric``) the mean of row 0, (current, desired), and the inverse of row 1, (desired,
    current) — ``FlowNetCRigidPose.pose_from_features``'s average."""
    if not symmetric:
        return np.asarray(xi[0], np.float64)
    fwd, bwd = xi[0], xi[1]
    R_b = rotation_matrices(bwd[None, 3:])[0]
    return np.concatenate([0.5 * (fwd[:3] - R_b.T @ bwd[:3]), 0.5 * (fwd[3:] - bwd[3:])])


def pose_from_rows(xi: np.ndarray, symmetric: bool) -> np.ndarray:
    """Pose ``(7,)`` ``[t, unit q wxyz, w >= 0]`` of :func:`average_rows`."""
    return pose_of_xi(average_rows(xi, symmetric))


def pose_of_xi(xi: np.ndarray) -> np.ndarray:
    """``ξ = (t, θu) (6,)`` → pose ``(7,)`` ``[t, unit q wxyz, w >= 0]``."""
    pose = np.concatenate([xi[:3], axis_angle_to_quaternion(xi[None, 3:])[0]])
    q = pose[3:] / max(np.linalg.norm(pose[3:]), 1e-8)
    return np.concatenate([pose[:3], q if q[0] >= 0 else -q])
