"""``scene=cad/tabletop``: a held-out scene built from real textured CAD assets that nobody here made.

The assets ship with the ``pybullet`` package (its ``pybullet_data`` folder; zlib licence, models
by Erwin Coumans and the Bullet contributors): the textured table (``table/table.obj`` +
``table.png``, assembled from its URDF's five boxes), the textured tray (``tray/tray_textured.obj``
+ ``tray.jpg``), Jenga blocks (``jenga/jenga.obj`` + ``jenga.png``), the duck (``duck.obj`` +
``duckCM.png``), a soccer ball (``soccerball.obj`` + ``colors16.png``) and the checker floor
(``plane.obj`` + ``checker_blue.png``), placed as a table-top scene under a spot and a point light.
Evaluated like the five VSSD scenes (same tiers, episodes and success criteria); training never
sees these assets (the training renderer uses procedural boxes only).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.sim.builders import SceneInfo, box_top_and_faces, obstacle_box

PACKAGE = "pybullet"


def assets_dir() -> Path:
    """``pybullet_data``'s folder; a clear error when the package is missing."""
    try:
        import pybullet_data
    except ImportError:
        raise VSLightningError("scene=cad/tabletop needs the assets of the `pybullet` package "
                               "(pip install pybullet; `make install` does it)") from None
    return Path(pybullet_data.getDataPath())


def _pose(xyz, yaw: float = 0.0, x_up_to_z: bool = False) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if x_up_to_z:  # a y-up mesh stood upright: Rx(+90°)
        R = R @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xyz
    return T


def build_tabletop(r) -> SceneInfo:
    d = assets_dir()
    targets, obstacles = [], []

    def add(rel, xyz, scale, yaw=0.0, y_up=False, target=True, half=None):
        r.add_mesh(d / rel, _pose(xyz, yaw, y_up), scale=scale)
        if target and half is not None:
            targets.append(box_top_and_faces(xyz, half, yaw))
        if half is not None:
            obstacles.append(obstacle_box(xyz, half, margin=0.15))

    add("plane.obj", (0.0, 0.0, 0.0), (0.25, 0.25, 1.0), target=False)  # 7.5 m × 7.5 m checker floor
    add("table/table.obj", (0.0, 0.0, 0.6), (1.5, 1.0, 0.05), half=(0.75, 0.5, 0.025))  # the URDF's top
    for x, y in ((-0.65, -0.4), (-0.65, 0.4), (0.65, -0.4), (0.65, 0.4)):  # and legs
        add("table/table.obj", (x, y, 0.29), (0.1, 0.1, 0.58), target=False, half=(0.05, 0.05, 0.29))
    add("tray/tray_textured.obj", (-0.35, 0.1, 0.626), 0.3, yaw=0.3, half=(0.18, 0.18, 0.04))
    for k in range(4):  # a small Jenga tower: two layers of two blocks
        z = 0.625 + 0.015 + 0.03 * (k // 2)
        yaw = 0.0 if k // 2 == 0 else np.pi / 2
        off = (-0.03 + 0.06 * (k % 2)) * np.array([0.0, 1.0]) if k // 2 == 0 else (-0.03 + 0.06 * (k % 2)) * np.array([1.0, 0.0])
        add("jenga/jenga.obj", (0.3 + off[0], -0.15 + off[1], z), (0.15, 0.05, 0.03), yaw=yaw, half=(0.075, 0.075, 0.015))
    add("duck.obj", (0.35, 0.25, 0.625), 0.08, yaw=-0.8, y_up=True, half=(0.07, 0.07, 0.07))
    add("soccerball.obj", (-0.05, -0.25, 0.625 + 0.07), 0.14, half=(0.07, 0.07, 0.07))
    r.add_ambient_light((0.25, 0.25, 0.25))
    r.add_spot_light((1.2, -1.2, 2.2), (-1.0, 1.0, -1.4), (8.0, 7.5, 7.0), 25, 70)
    r.add_point_light((-1.5, 0.5, 1.6), (2.5, 2.5, 3.0))
    return SceneInfo("tabletop", np.array([-1.4, -1.6, 0.95]), np.array([1.4, 1.2, 1.9]), np.concatenate(targets),
                     np.array([-3.7, -3.7, 0.0]), np.array([3.7, 3.7, 4.0]), (0.6, 1.6),
                     {"kind": "object_cad", "assets": f"{PACKAGE} pybullet_data (zlib licence)"},
                     np.asarray(obstacles).reshape(-1, 2, 3))
