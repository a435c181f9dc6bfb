"""The one conversion between OpenCV and SAPIEN camera frames, and ``look_at``.

Frames
------
* OpenCV camera frame (used for every pose, label and control law in this project):
  x right, y down, z forward (optical axis).
* SAPIEN camera entity frame: x forward, y left, z up.

A camera pose is always given as ``T_w_c`` (4×4, camera-to-world, OpenCV camera frame).
:func:`opencv_to_sapien_pose` is the only place that knows SAPIEN's convention. The camera
model itself (intrinsics, projection, back-projection) is :mod:`vs_lightning.camera`.
"""
from __future__ import annotations

import numpy as np

# Rotation taking OpenCV-camera coordinates to SAPIEN-camera coordinates:
#   x_sapien = z_cv (forward), y_sapien = -x_cv (left), z_sapien = -y_cv (up).
R_SAPIEN_OPENCV = np.array(
    [[0.0, 0.0, 1.0],
     [-1.0, 0.0, 0.0],
     [0.0, -1.0, 0.0]]
)


def opencv_to_sapien_pose(T_w_c: np.ndarray):
    """Convert a camera pose in the OpenCV convention to a ``sapien.Pose`` of the camera entity.

    Args:
        T_w_c: (4, 4) camera-to-world transform, camera frame = OpenCV (x right, y down, z fwd).

    Returns:
        ``sapien.Pose`` of the SAPIEN camera entity (x forward, y left, z up) in the world.
    """
    import sapien

    from vs_lightning.geometry import matrix_to_quaternion

    T = np.asarray(T_w_c, dtype=np.float64)
    R_w_sapien = T[:3, :3] @ R_SAPIEN_OPENCV.T
    q = matrix_to_quaternion(R_w_sapien)  # (w, x, y, z), as sapien.Pose expects
    return sapien.Pose(T[:3, 3].astype(np.float32), q.astype(np.float32))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose ``T_w_c`` (OpenCV frame) at ``eye`` looking at ``target``.

    The camera's z axis points at the target and its image "up" (−y) is as close as possible
    to the world ``up`` vector (default +z world).

    Args:
        eye, target: (3,) positions in the world frame (metres).
        up: (3,) world up direction.

    Returns:
        (4, 4) ``T_w_c``.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=np.float64)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-8:  # looking straight along "up": pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T
