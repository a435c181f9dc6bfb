"""Visual features: what a controller measures (ViSP ``vpBasicFeature`` style).

An :class:`Observation` is what the camera hands over at one instant. A :class:`Feature` is
given the desired observation once per episode and then measures the current one: the error ``s − s*`` and its interaction matrix, as a
:class:`~vs_lightning.servo.task.Measurement`. How that becomes a twist is the servo task's
business (``servo/task.py``). The features of this package:

* pose ``(t, θu)`` of ``T_c_cs`` (PBVS) — :func:`pose_measurement`, measured by the CNN
  (``controllers.py``), the ground truth (``oracle``) or keypoints + PnP (``servo/classical/pnp.py``);
* luminance (``servo/classical/photometric.py``);
* 2-D points from dense optical flow (``servo/classical/flow_ibvs.py``).

Also here: the image helpers those features share (grey conversion, the depth-validity mask,
the check that the runner handed over what a feature needs).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.task import Measurement

__all__ = ["Observation", "Feature", "pose_measurement", "LUMA_WEIGHTS", "gray", "valid_depth_mask", "require_inputs"]


@dataclass
class Observation:
    """What a camera sees at one instant. Fields a controller did not declare are ``None``.

    Attributes:
        rgb: (H, W, 3) uint8 image.
        depth: (H, W) float32 metres (0 = no surface), if the controller needs depth.
        K: (3, 3) intrinsics (OpenCV convention), if it needs intrinsics.
        T_w_c: (4, 4) ground-truth camera pose (OpenCV camera frame), if it needs ground truth.
    """

    rgb: np.ndarray
    depth: np.ndarray | None = None
    K: np.ndarray | None = None
    T_w_c: np.ndarray | None = None


class Feature(ABC):
    """What is measured. Subclasses implement :meth:`set_desired` and :meth:`measure`."""

    @abstractmethod
    def set_desired(self, desired: Observation) -> None:
        """Take ``s*`` from the desired observation (once per episode); raise if it is unusable."""

    @abstractmethod
    def measure(self, current: Observation) -> Measurement:
        """``s − s*`` (and ``L``) of the current observation."""


def pose_measurement(T_c_cs: np.ndarray, **info) -> Measurement:
    """The PBVS feature of an estimated relative pose.

    ``e = (t, θu)`` of ``T_c_cs = (R, t)`` (the desired camera seen from the current one, OpenCV
    frames; θu in radians). With ``s = (t, θu)`` and ``s* = 0`` the interaction matrix is
    ``−I`` up to the coupling terms (Chaumette & Hutchinson 2006), so the law is ``v = λ e``:
    the camera centre moves on a straight line to the goal and both errors decay as
    ``(1 − λ)^k``.

    Args:
        T_c_cs: (4, 4) relative pose.
        info: extra diagnostics for the measurement.

    Returns:
        a :class:`Measurement` with ``L = None`` and sizes ``translation_m`` (‖t‖) and
        ``rotation_deg`` (‖θu‖ in degrees).
    """
    from vs_lightning.geometry import matrix_to_axis_angle

    T = np.asarray(T_c_cs, dtype=np.float64)
    t = T[:3, 3]
    theta_u = matrix_to_axis_angle(T[:3, :3])
    t_err, r_err = float(np.linalg.norm(t)), float(np.degrees(np.linalg.norm(theta_u)))
    return Measurement(np.concatenate([t, theta_u]), None, {"translation_m": t_err, "rotation_deg": r_err},
                       info={"est_translation_mm": 1000 * t_err, "est_rotation_deg": r_err, **info})


#: ITU-R BT.601 luma weights of (R, G, B): OpenCV's ``RGB2GRAY``
LUMA_WEIGHTS = (0.299, 0.587, 0.114)


def gray(rgb: np.ndarray, dtype=np.uint8) -> np.ndarray:
    """(H, W, 3) uint8 RGB → (H, W) grey, BT.601 weights (:data:`LUMA_WEIGHTS`); a grey image is
    returned as it is, in ``dtype``.

    ``dtype=np.uint8``: OpenCV's conversion, rounded to grey levels (what keypoint detectors and
    optical flow take); ``np.float32``: the weighted sum unrounded (grey-level differences and
    gradients, e.g. the photometric trace and the desired views' structure test)."""
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim == 2:
        return rgb.astype(dtype)
    if np.dtype(dtype) == np.uint8:
        import cv2

        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return (rgb.astype(np.float32) @ np.array(LUMA_WEIGHTS, np.float32)).astype(dtype, copy=False)


def valid_depth_mask(depth: np.ndarray, max_jump: float) -> np.ndarray:
    """(H, W) bool: pixels whose 3×3 neighbourhood has a surface everywhere and no depth
    discontinuity (max − min below ``max_jump`` × the nearest depth)."""
    import cv2

    d = depth.astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    lo, hi = cv2.erode(d, k), cv2.dilate(d, k)
    return (lo > 0) & (hi - lo < max_jump * np.maximum(lo, 1e-6))


def require_inputs(obs: Observation, who: str, depth: bool = True) -> None:
    """Raise unless the observation carries the image, ``K`` and (if ``depth``) the depth map."""
    if obs.rgb is None or obs.K is None or (depth and obs.depth is None):
        raise VSLightningError(f"{who} controller needs the image, the intrinsics K and the depth map "
                               "(the runner hands them over when the controller declares them in `needs`)")
