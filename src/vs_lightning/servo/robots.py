"""Robots: how a commanded camera twist moves the camera.

Twists are ``[v, ω]`` in the current camera frame (OpenCV: x right, y down, z forward),
per iteration (dt = 1).
"""
from __future__ import annotations

import numpy as np

from vs_lightning.geometry import integrate_twist


class FreeFlyer:
    """6-DOF free-flying camera: the twist is integrated on SE(3), ``T ← T · exp(ξ)``."""

    name = "free_flyer"
    dof = 6

    def project(self, T_w_c: np.ndarray, twist: np.ndarray) -> np.ndarray:
        """The part of ``twist`` the robot can execute (all of it)."""
        return np.asarray(twist, dtype=np.float64)

    def level(self, T_w_c: np.ndarray) -> np.ndarray:
        """Poses this robot can hold (any)."""
        return T_w_c

    def step(self, T_w_c: np.ndarray, twist: np.ndarray) -> np.ndarray:
        return integrate_twist(T_w_c, self.project(T_w_c, twist), 1.0)


class Quadrotor:
    """4-DOF quadrotor with a forward camera (as the paper's Bebop): vx, vy, vz and yaw rate.

    Roll and pitch are held level: the camera's y axis stays aligned with world −z (gravity),
    so only rotation about that axis (yaw) is possible. A commanded twist is projected onto
    what the vehicle can do: the full translational velocity and the ω component about the
    vertical axis.
    """

    name = "quadrotor"
    dof = 4

    def project(self, T_w_c: np.ndarray, twist: np.ndarray) -> np.ndarray:
        twist = np.asarray(twist, dtype=np.float64)
        R = np.asarray(T_w_c, dtype=np.float64)[:3, :3]
        up_c = R.T @ np.array([0.0, 0.0, 1.0])  # world up in the camera frame (= −y for a level camera)
        w = twist[3:]
        return np.concatenate([twist[:3], up_c * float(up_c @ w)])

    def level(self, T_w_c: np.ndarray) -> np.ndarray:
        """Remove roll and pitch: keep position and the heading of the optical axis."""
        T = np.array(T_w_c, dtype=np.float64)
        z = T[:3, 2].copy()
        z[2] = 0.0
        if np.linalg.norm(z) < 1e-9:
            z = T[:3, 0].copy()
            z[2] = 0.0
        z /= np.linalg.norm(z)
        y = np.array([0.0, 0.0, -1.0])
        x = np.cross(y, z)
        T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
        return T

    def step(self, T_w_c: np.ndarray, twist: np.ndarray) -> np.ndarray:
        T = integrate_twist(T_w_c, self.project(T_w_c, twist), 1.0)
        return self.level(T)  # remove numerical drift of roll/pitch


#: a level camera (optical axis horizontal, image y axis pointing down): the pose the live loop
#: assumes of a quadrotor's camera, whose real pose it does not know
LEVEL_CAMERA = Quadrotor().level(np.eye(4))


def make_robot(name: str):
    from vs_lightning.errors import VSLightningError

    robots = {"free_flyer": FreeFlyer, "quadrotor": Quadrotor}
    if name not in robots:
        raise VSLightningError(f"robot={name!r}: expected one of {sorted(robots)}")
    return robots[name]()
