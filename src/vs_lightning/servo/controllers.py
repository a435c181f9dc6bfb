"""Servo controllers behind one interface: a feature and a servo task (ViSP ``vpServo`` style).

A controller is reset with the *desired* observation, then called once per iteration with
the *current* one in two stages that the episode runner times separately:

* ``estimate(obs)`` — the *feature* measures the error ``s − s*`` and its interaction matrix
  (``servo/features.py``: the CNN's or the ground truth's ``T_c_cs`` here, keypoints + PnP in
  ``servo/pnp.py``, luminance in ``servo/photometric.py``, flow points in ``servo/flow_ibvs.py``);
* ``control(measurement)`` — the *servo task* (``servo/task.py``) turns it into a camera twist
  ``[v, ω]`` (camera frame, m/iteration and rad/iteration) and says whether its stop test holds.

Each controller declares what it needs (:data:`NEEDS_*`); the runner only hands over what is
declared, so the table of results can say honestly what each method used.
"""
from __future__ import annotations

import sys
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.features import Feature, Observation, pose_measurement
from vs_lightning.servo.keyframe_depth import KeyframeDepth
from vs_lightning.servo.motion_scale import MotionScale, ScaledPose
from vs_lightning.servo.task import ControlOutput, Measurement, ServoTask, StopTest

if TYPE_CHECKING:
    import numpy as np

    from vs_lightning.models.estimator import RelativePoseEstimator

__all__ = ["Observation", "ControlOutput", "Controller", "FeatureController", "pbvs_task", "OracleController",
           "CNNController", "NEEDS_IMAGES", "NEEDS_INTRINSICS", "NEEDS_DEPTH", "NEEDS_GROUND_TRUTH"]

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
        if told is not None:  # a feature that measures with the loop's own baseline (servo/keyframe_depth.py)
            told(T_prev_c)

    def reset(self, desired: Observation) -> None:
        self.feature.set_desired(desired)
        self.task.reset()

    def estimate(self, current: Observation) -> Measurement:
        return self.feature.measure(current)

    def control(self, estimate: Measurement) -> ControlOutput:
        out = self.task.step(estimate)
        moved = getattr(self.feature, "moved", None)
        if moved is not None:  # a feature that learns from the loop's own motion (servo/motion_scale.py)
            moved(out.twist)
        return out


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


class NetworkPose(Feature):
    """``T_c_cs`` regressed by the network from the current and the desired image, through any
    :class:`~vs_lightning.models.estimator.RelativePoseEstimator` (eager or ONNX Runtime).

    ``network_every`` > 1 (a refining rigid network only): while the last estimate is within
    ``within_m`` and ``within_rad`` of the goal, the network runs every ``network_every``-th
    iteration and the steps between are the direct refinement alone, from the last estimate with
    the last network run's maps (the estimator's ``track_pose``). Far from the goal every step is
    the network's. The measurement's ``info["tracked"]`` says which. ``predict``: a tracked step
    starts from the last estimate moved by the twist commanded since (``exp(ξ)⁻¹ · T̂``, the
    controller reports it through :meth:`moved`) instead of the last estimate itself — where the
    refinement finds no better alignment, the estimate then follows the camera's own motion rather
    than repeating the last one."""

    def __init__(self, estimator: RelativePoseEstimator, network_every: int = 1, within_m: float = 0.02,
                 within_rad: float = 0.035, predict: bool = False):
        self.estimator = estimator
        self.network_every, self.within_m, self.within_rad = int(network_every), float(within_m), float(within_rad)
        self.predict = bool(predict)
        self._since_network = 0
        self._twist = None

    def set_desired(self, desired: Observation) -> None:
        self.estimator.set_desired(desired.rgb)  # ONNX: preprocessed and encoded once per episode
        self._since_network = 0
        self._twist = None

    def moved(self, twist) -> None:
        """The twist ``(6,)`` commanded after the last measurement (what ``predict`` moves it by)."""
        self._twist = twist

    def odometry(self, T_prev_c) -> None:
        """The robot's motion over the last iteration (:meth:`Controller.odometry`), for the
        estimator's keyframes when it keeps them (``controller.keyframe_depth``)."""
        keyframes = getattr(self.estimator, "keyframes", None)
        if keyframes is not None:
            keyframes.moved(T_prev_c)

    def _tracks(self) -> bool:
        import numpy as np

        last = getattr(self.estimator, "last_maps", None)
        return (self.network_every > 1 and last is not None and self._since_network < self.network_every - 1
                and float(np.linalg.norm(last.xi[:3])) < self.within_m
                and float(np.linalg.norm(last.xi[3:])) < self.within_rad)

    def measure(self, current: Observation) -> Measurement:
        if self._tracks():
            from vs_lightning.geometry import pose_to_matrix

            self._since_network += 1
            if self.predict and self._twist is not None:
                last = self.estimator.last_maps
                last.xi = moved_xi(last.xi, self._twist)
            return pose_measurement(pose_to_matrix(self.estimator.track_pose(current.rgb)[None])[0], tracked=True)
        self._since_network = 0
        return pose_measurement(self.estimator.predict(current.rgb), tracked=False)


def moved_xi(xi, twist):
    """``ξ = (t, θu) (6,)`` of ``T_c_cs`` after the camera moved by ``twist`` ``[v, ω]`` (its own
    frame, one iteration): that of ``exp(twist)⁻¹ · T_c_cs``."""
    import numpy as np

    from vs_lightning.geometry import (axis_angle_to_matrix, invert_transform, make_transform, matrix_to_axis_angle,
                                       se3_exp)

    xi = np.asarray(xi, np.float64)
    T = invert_transform(se3_exp(np.asarray(twist, np.float64))) @ make_transform(axis_angle_to_matrix(xi[3:]), xi[:3])
    return np.concatenate([T[:3, 3], matrix_to_axis_angle(T[:3, :3])])


class OracleController(FeatureController):
    """Ground-truth ``T_c_cs`` through the same PBVS law: the upper bound of any PBVS estimator."""

    name = "oracle"
    needs = frozenset({NEEDS_GROUND_TRUTH})

    def __init__(self, gain: float = 0.2, stop_translation_m: float = 0.0005, stop_rotation_deg: float = 0.05,
                 stop_patience: int = 1, max_step_m: float = 0.05, max_step_deg: float = 5.0):
        super().__init__(GroundTruthPose(), pbvs_task("oracle", gain, stop_translation_m, stop_rotation_deg,
                                                      stop_patience, max_step_m, max_step_deg))


#: the CNN controller's direct refinement when none is given (conf/controller/cnn.yaml's setting;
#: :class:`~vs_lightning.models.direct.DirectRefiner`'s other fields at their defaults)
PHOTOMETRIC_DEFAULT = {"iterations": 5}
#: ``controller.tracking`` (conf/controller/cnn.yaml): within 50 mm and 2° of the goal the network
#: every 5th iteration, the refinement alone between
TRACKING_FIELDS = {"network_every": 5, "within_mm": 50.0, "within_deg": 2.0, "predict": False}


def tracking_settings(settings) -> dict:
    """``controller.tracking`` (a mapping of :data:`TRACKING_FIELDS`; None: the defaults) checked:
    one clear error naming the setting."""
    import math

    fields = dict(TRACKING_FIELDS, **dict(settings or {}))
    unknown = sorted(set(fields) - set(TRACKING_FIELDS))
    if unknown:
        raise VSLightningError(f"controller.tracking: unknown setting(s) {', '.join(unknown)}; "
                               f"expected {', '.join(TRACKING_FIELDS)}")
    every = fields["network_every"]
    if isinstance(every, bool) or not isinstance(every, (int, float)) or every != int(every) or every < 1:
        raise VSLightningError(f"controller.tracking.network_every={every!r}: expected a whole number >= 1 "
                               "(1: the network at every iteration)")
    for key in ("within_mm", "within_deg"):
        v = fields[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise VSLightningError(f"controller.tracking.{key}={v!r}: expected a number > 0")
    if not isinstance(fields["predict"], bool):
        raise VSLightningError(f"controller.tracking.predict={fields['predict']!r}: expected true or false")
    return {"network_every": int(every), "within_m": float(fields["within_mm"]) / 1000.0,
            "predict": fields["predict"],
            "within_rad": math.radians(float(fields["within_deg"]))}

#: the CNN controller's inference paths (``controller.backend``)
BACKENDS = ("onnx", "onnx_int8", "torch")


class CNNController(FeatureController):
    """The paper's controller: the network's ``T_c_cs`` from the two images only.

    ``ckpt``: a checkpoint path, ``"shipped"`` (the model in ``vs_lightning/weights``) or
    ``"auto"`` (``pipeline_ckpt`` when it exists, else the shipped model); see
    :func:`vs_lightning.models.release.resolve_checkpoint`.

    ``backend``: ``"onnx"`` (default) runs the network on ONNX Runtime with the desired image
    encoded once per episode (:class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator`;
    same poses as the eager network to ~1e-7, 2–3x faster on one thread); ``"torch"`` runs the
    eager PyTorch network (:class:`~vs_lightning.models.estimator.PoseEstimator`, any ``device``);
    ``"onnx_int8"`` the ONNX graphs with int8 convolutions
    (:mod:`vs_lightning.servo.onnx_int8`: calibrated once per checkpoint on rendered
    training-family scenes, cached; faster on one CPU thread, poses within rounding of the
    network's own error — docs/model.md measures both).

    The defaults are ``conf/controller/cnn.yaml``'s (``evaluate.py controller=cnn``; a test keeps
    them equal): gain 0.25, the stop rule "estimate < 1 mm and 0.3° for 8 iterations" (docs/model.md).

    ``photometric``: the direct refinement of each estimate on the two images
    (:class:`~vs_lightning.models.direct.DirectRefiner`'s fields; None: :data:`PHOTOMETRIC_DEFAULT`,
    ``{"iterations": 0}``: the network's own estimate). The rigid network only (every backend);
    for another it says once that it is not applied.

    ``tracking``: :data:`TRACKING_FIELDS` (None: those defaults) — near the goal the network every
    ``network_every``-th iteration and the refinement alone between (:class:`NetworkPose`); off
    without a refinement.

    ``motion_scale``: :class:`~vs_lightning.servo.motion_scale.MotionScale`'s fields (None: off) —
    the estimated translation's scale fitted on the loop's own commanded steps and divided out
    (:class:`~vs_lightning.servo.motion_scale.ScaledPose`).

    ``keyframe_depth``: :data:`~vs_lightning.servo.keyframe_depth.KEYFRAME_FIELDS` (None: those
    defaults, on; ``{"enabled": False}``: off) — the network's inverse depths rescaled by a frame
    the loop kept ``baseline_mm`` back along its path, measured photometrically per image block (or by
    the matcher's flow, per cell) (:class:`~vs_lightning.servo.keyframe_depth.KeyframeDepth`; the ONNX
    backends and the rigid network only; the motion is the robot's odometry)."""

    name = "cnn"
    needs = frozenset({NEEDS_IMAGES})

    def __init__(self, ckpt: str | None = "auto", gain: float = 0.25, device: str = "cpu", threads: int | None = 1,
                 pipeline_ckpt: str | None = None, backend: str = "onnx", stop_translation_m: float = 0.001,
                 stop_rotation_deg: float = 0.3, stop_patience: int = 8, max_step_m: float = 0.05,
                 max_step_deg: float = 5.0, photometric: dict | None = None, tracking: dict | None = None,
                 motion_scale: dict | None = None, keyframe_depth: dict | None = None):
        from vs_lightning.models.direct import DirectRefiner

        refiner = DirectRefiner.from_settings(PHOTOMETRIC_DEFAULT if photometric is None else photometric,
                                              "controller.photometric")
        track = tracking_settings(tracking)
        scale = MotionScale.from_settings(motion_scale, "controller.motion_scale")
        keyframes = KeyframeDepth.from_settings(keyframe_depth)
        task = pbvs_task("cnn", gain, stop_translation_m, stop_rotation_deg, stop_patience, max_step_m, max_step_deg)
        if backend not in BACKENDS:
            raise VSLightningError(f"controller.backend={backend!r}: expected one of {', '.join(BACKENDS)}")
        if backend != "torch" and device != "cpu":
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
        elif backend == "onnx_int8":
            from vs_lightning.servo.onnx_int8 import load_int8_estimator

            self.estimator = load_int8_estimator(path, threads=int(threads or 1))
        else:
            import torch

            if threads:  # one thread: the render and the network alternate; 2 threads spin under load
                torch.set_num_threads(int(threads))
            from vs_lightning.models import PoseEstimator

            self.estimator = PoseEstimator.from_checkpoint(path, device=device)
        self.photometric_applied = bool(refiner.iterations) and self.estimator.split
        if self.photometric_applied:
            self.estimator.direct = refiner
        elif refiner.iterations:
            print("controller.photometric: not applied (this network solves no rigid motion from maps; "
                  "model=flownetc_rigid does)", file=sys.stderr)
        # tracked steps are the refinement alone: without one every step is the network's (said
        # only where a refinement runs that cannot track: mode=flow refines the flow, each_row both orders)
        if track["network_every"] > 1 and not (self.photometric_applied and refiner.mode == "pose"
                                                 and not refiner.each_row):
            if self.photometric_applied:
                print("controller.tracking: not applied (it needs controller.photometric.mode=pose and "
                      "each_row=false)", file=sys.stderr)
            track["network_every"] = 1
        self.tracking = track
        self.keyframe_depth_applied = keyframes.enabled and backend != "torch" and self.estimator.split
        if self.keyframe_depth_applied:
            self.estimator.keyframes = keyframes
        elif keyframes.enabled:
            print("controller.keyframe_depth: not applied (it needs an ONNX backend and the rigid network, "
                  "model=flownetc_rigid)", file=sys.stderr)
        feature = NetworkPose(self.estimator, **track)
        super().__init__(ScaledPose(feature, scale) if scale.enabled else feature, task)
