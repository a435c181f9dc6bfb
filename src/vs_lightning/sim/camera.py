"""Pinhole camera model and the one conversion between OpenCV and SAPIEN camera frames.

Frames
------
* OpenCV camera frame (used for every pose, label and control law in this project):
  x right, y down, z forward (optical axis).
* SAPIEN camera entity frame: x forward, y left, z up.

A camera pose is always given as ``T_w_c`` (4×4, camera-to-world, OpenCV camera frame).
:func:`opencv_to_sapien_pose` is the only place that knows SAPIEN's convention.

Intrinsics
----------
``K`` follows OpenCV's pixel convention: pixel ``(u, v)`` has its centre at integer
coordinates, so the principal point of a W×H image rendered with a centred optical axis
is ``((W − 1) / 2, (H − 1) / 2)``. (SAPIEN reports ``cx = W / 2`` because it puts pixel
centres at ``i + 0.5``; we subtract that half pixel here.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Rotation taking OpenCV-camera coordinates to SAPIEN-camera coordinates:
#   x_sapien = z_cv (forward), y_sapien = -x_cv (left), z_sapien = -y_cv (up).
R_SAPIEN_OPENCV = np.array(
    [[0.0, 0.0, 1.0],
     [-1.0, 0.0, 0.0],
     [0.0, -1.0, 0.0]]
)


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with square pixels and a centred principal point.

    Args:
        width, height: image size in pixels.
        fovy_deg: vertical field of view in degrees.
        near, far: clipping distances in metres.
    """

    width: int
    height: int
    fovy_deg: float = 60.0
    near: float = 0.01
    far: float = 100.0

    def __post_init__(self) -> None:
        from vs_lightning.errors import VSLightningError

        if self.width < 2 or self.height < 2:
            raise VSLightningError(f"camera size must be at least 2×2 pixels, got {self.width}×{self.height}")
        if not 1.0 < self.fovy_deg < 179.0:
            raise VSLightningError(f"camera fovy_deg must be in (1, 179) degrees, got {self.fovy_deg}")
        if not 0 < self.near < self.far:
            raise VSLightningError(f"camera clipping must satisfy 0 < near < far, got near={self.near}, far={self.far}")

    @property
    def fovy(self) -> float:
        """Vertical field of view in radians."""
        return math.radians(self.fovy_deg)

    @property
    def focal(self) -> float:
        """Focal length in pixels (fx = fy)."""
        return 0.5 * self.height / math.tan(0.5 * self.fovy)

    @property
    def K(self) -> np.ndarray:
        """3×3 intrinsics matrix, OpenCV pixel convention (pixel centres at integers)."""
        f = self.focal
        return np.array(
            [[f, 0.0, (self.width - 1) / 2.0],
             [0.0, f, (self.height - 1) / 2.0],
             [0.0, 0.0, 1.0]]
        )

    def project(self, points_c: np.ndarray) -> np.ndarray:
        """Project points in the OpenCV camera frame to pixels.

        Args:
            points_c: (..., 3) points in the camera frame (z > 0 in front of the camera).

        Returns:
            (..., 2) pixel coordinates (u, v), OpenCV convention.
        """
        p = np.asarray(points_c, dtype=np.float64)
        uvw = p @ self.K.T
        return uvw[..., :2] / uvw[..., 2:3]

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Back-project a depth map (metres, z along the optical axis) to camera-frame points.

        Args:
            depth: (H, W) depth in metres; 0 marks pixels without a surface.

        Returns:
            (H, W, 3) points in the OpenCV camera frame (0 where depth is 0).
        """
        h, w = depth.shape
        K = self.K
        u, v = np.meshgrid(np.arange(w), np.arange(h))
        z = depth.astype(np.float64)
        x = (u - K[0, 2]) / K[0, 0] * z
        y = (v - K[1, 2]) / K[1, 1] * z
        return np.stack([x, y, z], axis=-1)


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


def sapien_to_opencv_pose(pose) -> np.ndarray:
    """Inverse of :func:`opencv_to_sapien_pose`: ``sapien.Pose`` of a camera entity → ``T_w_c`` (4×4, OpenCV)."""
    T_w_sapien = np.asarray(pose.to_transformation_matrix(), dtype=np.float64)
    T = np.eye(4)
    T[:3, :3] = T_w_sapien[:3, :3] @ R_SAPIEN_OPENCV
    T[:3, 3] = T_w_sapien[:3, 3]
    return T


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
