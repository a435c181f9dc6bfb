"""Servo controllers behind one interface (ViSP vpServo style: feature ≠ control law).

A controller is reset with the *desired* observation, then called once per iteration with
the *current* one in two stages that the episode runner times separately:

* ``estimate(obs)`` — measure the visual feature (e.g. the CNN's ``T_c_cs``, a PnP pose, a
  photometric error with its interaction matrix);
* ``control(estimate)`` — turn it into a camera twist ``[v, ω]`` (camera frame, m/iteration and
  rad/iteration) and say whether the controller's own stop test holds.

Each controller declares what it needs (:data:`NEEDS_*`); the runner only hands over what is
declared, so the table of results can say honestly what each method used.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.laws import pbvs_twist

NEEDS_IMAGES = "images"
NEEDS_INTRINSICS = "intrinsics"
NEEDS_DEPTH = "depth"
NEEDS_GROUND_TRUTH = "ground_truth"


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


@dataclass
class ControlOutput:
    """One iteration's command.

    Attributes:
        twist: (6,) ``[vx, vy, vz, wx, wy, wz]`` in the current camera frame (per iteration).
        converged: the controller's own stop test holds.
        info: diagnostics (estimated errors, inlier counts, ...), logged per iteration.
    """

    twist: np.ndarray
    converged: bool = False
    info: dict[str, Any] = field(default_factory=dict)


class Controller(ABC):
    """Base class. Subclasses set ``name`` and ``needs`` and implement the three methods."""

    name: str = "controller"
    needs: frozenset[str] = frozenset({NEEDS_IMAGES})

    @abstractmethod
    def reset(self, desired: Observation) -> None:
        """Start a new episode towards ``desired``."""

    @abstractmethod
    def estimate(self, current: Observation) -> Any:
        """Measure the feature error of ``current`` w.r.t. the desired observation."""

    @abstractmethod
    def control(self, estimate: Any) -> ControlOutput:
        """Turn an estimate into a twist and a stop decision."""


class PBVSController(Controller):
    """Shared PBVS logic: the estimate is ``T_c_cs``; the law is :func:`pbvs_twist`.

    Stops when the *estimated* error stays below ``stop_translation_m`` and
    ``stop_rotation_deg`` for ``stop_patience`` consecutive iterations.
    """

    def __init__(self, gain: float = 0.2, stop_translation_m: float = 0.002, stop_rotation_deg: float = 0.2,
                 stop_patience: int = 3, max_step_m: float = 0.05, max_step_deg: float = 5.0):
        if not 0 < gain <= 1:
            raise VSLightningError(f"controller.gain={gain}: expected 0 < gain <= 1 (fraction of the error per iteration)")
        self.gain, self.stop_t, self.stop_r = float(gain), float(stop_translation_m), float(stop_rotation_deg)
        self.patience, self.max_step_m, self.max_step_deg = int(stop_patience), float(max_step_m), float(max_step_deg)
        self._calm = 0

    def reset(self, desired: Observation) -> None:
        self._calm = 0

    def control(self, estimate: np.ndarray | None) -> ControlOutput:
        if estimate is None:  # no estimate this iteration (e.g. too few inliers): hold still
            self._calm = 0
            return ControlOutput(np.zeros(6), False, {"valid": False})
        twist, t_err, r_err = pbvs_twist(estimate, self.gain, self.max_step_m, self.max_step_deg)
        small = t_err < self.stop_t and r_err < self.stop_r
        self._calm = self._calm + 1 if small else 0
        return ControlOutput(twist, self._calm >= self.patience,
                             {"valid": True, "est_translation_mm": 1000 * t_err, "est_rotation_deg": r_err})


class OracleController(PBVSController):
    """Ground-truth ``T_c_cs`` through the same PBVS law: the upper bound of any PBVS estimator."""

    name = "oracle"
    needs = frozenset({NEEDS_GROUND_TRUTH})

    def __init__(self, gain: float = 0.2, stop_translation_m: float = 0.0005, stop_rotation_deg: float = 0.05,
                 stop_patience: int = 1, **kw):
        super().__init__(gain, stop_translation_m, stop_rotation_deg, stop_patience, **kw)
        self._T_w_cs = None

    def reset(self, desired: Observation) -> None:
        super().reset(desired)
        if desired.T_w_c is None:
            raise VSLightningError("oracle controller needs the desired ground-truth pose (T_w_c)")
        self._T_w_cs = desired.T_w_c

    def estimate(self, current: Observation) -> np.ndarray:
        from vs_lightning.geometry import relative_pose

        return relative_pose(current.T_w_c, self._T_w_cs)


class CNNController(PBVSController):
    """The paper's controller: the network's ``T_c_cs`` from the two images only.

    ``ckpt``: a checkpoint path, ``"shipped"`` (the model in ``vs_lightning/weights``) or
    ``"auto"`` (``pipeline_ckpt`` when it exists, else the shipped model); see
    :func:`vs_lightning.models.release.resolve_checkpoint`.

    ``backend``: ``"onnx"`` (default) runs the network on ONNX Runtime with the desired image
    encoded once per episode (:class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator`;
    same poses as the eager network to ~1e-7, 2–3x faster on one thread); ``"torch"`` runs the
    eager PyTorch network (:class:`~vs_lightning.models.estimator.PoseEstimator`, any ``device``)."""

    name = "cnn"
    needs = frozenset({NEEDS_IMAGES})

    def __init__(self, ckpt: str | None = "auto", gain: float = 0.2, device: str = "cpu", threads: int | None = 1,
                 pipeline_ckpt: str | None = None, backend: str = "onnx", **kw):
        super().__init__(gain, **kw)
        if backend not in ("onnx", "torch"):
            raise VSLightningError(f"controller.backend={backend!r}: expected onnx or torch")
        if backend == "onnx" and device != "cpu":
            raise VSLightningError(f"controller.device={device!r}: the onnx backend runs on the CPU; "
                                   "use controller.backend=torch for another device")
        from vs_lightning.models.release import resolve_checkpoint

        try:  # ckpt=auto: the pipeline's checkpoint, else the shipped model (and say which)
            path, self.checkpoint_source = resolve_checkpoint(ckpt, default=pipeline_ckpt)
        except VSLightningError as exc:
            raise VSLightningError(f"controller.ckpt: {exc}") from None
        self.checkpoint, self.backend = str(path), backend
        if backend == "onnx":
            from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

            self.estimator = OnnxPoseEstimator.from_checkpoint(path, threads=int(threads or 1))
        else:
            import torch

            if threads:  # one thread: the render and the network alternate; 2 threads spin under load
                torch.set_num_threads(int(threads))
            from vs_lightning.models import PoseEstimator

            self.estimator = PoseEstimator.from_checkpoint(path, device=device)
        self._desired_rgb = None

    def reset(self, desired: Observation) -> None:
        super().reset(desired)
        self._desired_rgb = desired.rgb
        if self.backend == "onnx":
            self.estimator.set_desired(desired.rgb)  # preprocessed and encoded once per episode

    def estimate(self, current: Observation) -> np.ndarray:
        return self.estimator.predict(current.rgb, self._desired_rgb)
