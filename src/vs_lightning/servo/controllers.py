"""Servo controllers behind one interface: a feature and a servo task (ViSP ``vpServo`` style).

A controller is reset with the *desired* observation, then called once per iteration with
the *current* one in two stages that the episode runner times separately:

* ``estimate(obs)`` — the *feature* measures the error ``s − s*`` and its interaction matrix
  (``servo/features.py``: the CNN's or the ground truth's ``T_c_cs`` here, keypoints + PnP in
  ``servo/classical/pnp.py``, luminance in ``servo/classical/photometric.py``, flow points in ``servo/classical/flow_ibvs.py``);
* ``control(measurement)`` — the *servo task* (``servo/task.py``) turns it into a camera twist
  ``[v, ω]`` (camera frame, m/iteration and rad/iteration) and says whether its stop test holds.

Each controller declares what it needs (:data:`NEEDS_*`); the runner only hands over what is
declared, so the table of results can say honestly what each method used.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.features import Feature, Observation, pose_measurement
from vs_lightning.servo.task import ControlOutput, Measurement, ServoTask, StopTest

if TYPE_CHECKING:
    import numpy as np

__all__ = ["Observation", "ControlOutput", "Controller", "FeatureController", "pbvs_task", "OracleController",
           "NEEDS_IMAGES", "NEEDS_INTRINSICS", "NEEDS_DEPTH", "NEEDS_GROUND_TRUTH"]

NEEDS_IMAGES = "images"
NEEDS_INTRINSICS = "intrinsics"
NEEDS_DEPTH = "depth"
NEEDS_GROUND_TRUTH = "ground_truth"


class Controller(ABC):
    """The interface the runner and the live loop call. Subclasses set ``name`` and ``needs``."""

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

    def odometry(self, T_prev_c: np.ndarray) -> None:
        """The camera's motion over the last iteration as the robot executed it: ``T_prev_c``
        (4, 4), the new camera in the previous one's frame (OpenCV frames, metres) — the robot's
        own odometry, told after each step; a controller that learns from its motion uses it."""


class FeatureController(Controller):
    """A :class:`~vs_lightning.servo.features.Feature` driven by a :class:`~vs_lightning.servo.task.ServoTask`."""

    def __init__(self, feature: Feature, task: ServoTask):
        self.feature, self.task = feature, task

    def odometry(self, T_prev_c: np.ndarray) -> None:
        told = getattr(self.feature, "odometry", None)
        if told is not None:  # a feature that measures with the loop's own baseline (servo/cnn/keyframes.py)
            told(T_prev_c)

    def reset(self, desired: Observation) -> None:
        self.feature.set_desired(desired)
        self.task.reset()

    def estimate(self, current: Observation) -> Measurement:
        return self.feature.measure(current)

    def control(self, estimate: Measurement) -> ControlOutput:
        return self.task.step(estimate)


def pbvs_task(who: str, gain: float = 0.2, stop_translation_m: float = 0.002, stop_rotation_deg: float = 0.2,
              stop_patience: int = 3, max_step_m: float = 0.05, max_step_deg: float = 5.0, max_failures: int = 0,
              also_stop_when: tuple[dict[str, float], ...] = ()) -> ServoTask:
    """The PBVS task shared by ``cnn``, ``oracle`` and ``pnp``: ``v = λ (t, θu)``, saturated.

    Stops when the *estimated* error stays below ``stop_translation_m`` and
    ``stop_rotation_deg`` (or any clause of ``also_stop_when`` holds) for ``stop_patience``
    consecutive iterations.
    """
    if not 0 < gain <= 1:
        raise VSLightningError(f"controller.gain={gain}: expected 0 < gain <= 1 (fraction of the error per iteration)")
    stop = StopTest(({"translation_m": float(stop_translation_m), "rotation_deg": float(stop_rotation_deg)},
                     *also_stop_when), patience=int(stop_patience))
    return ServoTask(who, gain, stop, float(max_step_m), float(max_step_deg), max_failures=max_failures)


class GroundTruthPose(Feature):
    """``T_c_cs`` from the ground-truth poses of both cameras."""

    def set_desired(self, desired: Observation) -> None:
        if desired.T_w_c is None:
            raise VSLightningError("oracle controller needs the desired ground-truth pose (T_w_c)")
        self._T_w_cs = desired.T_w_c

    def measure(self, current: Observation) -> Measurement:
        from vs_lightning.geometry import relative_pose

        return pose_measurement(relative_pose(current.T_w_c, self._T_w_cs))


class OracleController(FeatureController):
    """Ground-truth ``T_c_cs`` through the same PBVS law: the upper bound of any PBVS estimator."""

    name = "oracle"
    needs = frozenset({NEEDS_GROUND_TRUTH})

    def __init__(self, gain: float = 0.2, stop_translation_m: float = 0.0005, stop_rotation_deg: float = 0.05,
                 stop_patience: int = 1, max_step_m: float = 0.05, max_step_deg: float = 5.0):
        super().__init__(GroundTruthPose(), pbvs_task("oracle", gain, stop_translation_m, stop_rotation_deg,
                                                      stop_patience, max_step_m, max_step_deg))
