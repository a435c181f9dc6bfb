"""The CNN controller: the network's ``T_c_cs`` from the two images, through one pipeline.

:meth:`CNNPose.measure` is the whole method, in the order it runs:

1. the network's maps — flow, inverse depth, confidence — of (current, desired), from the
   backend (:mod:`vs_lightning.servo.cnn.network`: torch, ONNX or int8; the desired image is
   encoded once per episode);
2. keyframe depth: the inverse depths rescaled by a frame the loop kept ``baseline_mm`` back
   along its path (:class:`~vs_lightning.servo.cnn.keyframes.KeyframeDepth`, the robot's odometry);
3. the rigid solve of the maps (:func:`~vs_lightning.models.rigid_solve.rigid_xi_numpy`, both
   image orders averaged);
4. the direct refinement of that estimate on the images
   (:class:`~vs_lightning.models.direct.DirectRefiner`);
5. near the goal, on most steps, the refinement alone from the last estimate instead of 1–4
   (:class:`~vs_lightning.servo.cnn.tracking.TrackingSchedule`, :func:`~vs_lightning.models.direct.track`);

then the PBVS law and its stop rule (:func:`~vs_lightning.servo.controllers.pbvs_task`). The
settings and their defaults are :class:`~vs_lightning.servo.cnn.settings.CNNSettings`. A stage
the checkpoint's network cannot run (a network that regresses its pose directly has no maps) is
an error naming the setting that turns it off.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import pose_to_matrix, quaternion_to_matrix
from vs_lightning.models.direct import DirectRefiner, TrackedMaps, track
from vs_lightning.models.rigid_solve import average_rows, pose_from_rows, pose_of_xi, rigid_xi_numpy
from vs_lightning.servo.cnn.keyframes import KeyframeDepth
from vs_lightning.servo.cnn.settings import CNNSettings, cnn_settings
from vs_lightning.servo.cnn.tracking import TrackingSchedule
from vs_lightning.servo.controllers import NEEDS_IMAGES, FeatureController, pbvs_task
from vs_lightning.servo.features import Feature, Observation, pose_measurement
from vs_lightning.servo.task import Measurement

__all__ = ["CNNPose", "CNNController"]


def _matrix(pose: np.ndarray) -> np.ndarray:
    """``(7,)`` pose ``[t, q wxyz]`` → ``T`` (4, 4) float64."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(pose[None, 3:])[0]
    T[:3, 3] = pose[:3]
    return T


class CNNPose(Feature):
    """The CNN's PBVS feature: ``T_c_cs`` from the network's maps, corrected, solved and refined
    (the module docstring). ``network``: a backend; ``refiner``: the refinement (``iterations``
    0: off, and the tracked steps with it); ``keyframes``: the keyframe depth, or None (off)."""

    def __init__(self, network, refiner: DirectRefiner, tracking: TrackingSchedule, keyframes: KeyframeDepth | None):
        self.network, self.refiner, self.tracking, self.keyframes = network, refiner, tracking, keyframes
        self.refines = refiner.iterations > 0
        self._solver = {k: v for k, v in network.solver.items() if k != "symmetric"}
        self.symmetric, self.focal = bool(network.solver["symmetric"]), float(network.solver["focal"])
        self.last: TrackedMaps | None = None  # the last estimate and the maps it came from

    def set_desired(self, desired: Observation) -> None:
        x = self.network.input(desired.rgb, "desired")
        self._desired_features = self.network.encode(x)
        self._desired_image = self.refiner.prepare(x[0])
        self.last = None
        self.tracking.reset()
        if self.keyframes is not None:
            self.keyframes.reset()

    def odometry(self, T_prev_c: np.ndarray) -> None:
        """The robot's motion over the last iteration, for the keyframes."""
        if self.keyframes is not None:
            self.keyframes.moved(T_prev_c)

    def measure(self, current: Observation) -> Measurement:
        T_c_cs, tracked = self.estimate(current.rgb)
        return pose_measurement(T_c_cs, tracked=tracked)

    def estimate(self, current_rgb: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(T_c_cs (4, 4), tracked)`` of the current image: the stages in order (module docstring)."""
        x = self.network.input(current_rgb, "current")
        if self.refines and self.tracking.tracks(None if self.last is None else self.last.xi):
            xi = track(self.refiner, self.last, self.refiner.prepare(x[0]), self._desired_image)  # 5.
            return pose_to_matrix(pose_of_xi(xi)[None])[0], True
        maps = self.network.maps(x, self._desired_features)  # 1.
        image = self.refiner.prepare(x[0]) if self.refines or self.keyframes is not None else None
        if self.keyframes is not None:
            maps = self.keyframes.correct(maps, image, self.refiner, self.focal)  # 2.
        rows = rigid_xi_numpy(*maps, **self._solver)  # 3.
        if not self.refines:
            return _matrix(pose_from_rows(rows, self.symmetric)), False
        _, rho, conf = maps
        xi = self.refiner.refine(image, self._desired_image, rho[0, 0], conf[0, 0], average_rows(rows, self.symmetric),
                                 self.focal)  # 4.
        self.last = TrackedMaps(rho[0, 0], conf[0, 0], self.focal, xi,
                                *((rho[1, 0], conf[1, 0]) if self.symmetric else ()))
        return _matrix(pose_of_xi(xi)), False

    def estimate_pair(self, current_rgb: np.ndarray, desired_rgb: np.ndarray, keyframe=None) -> np.ndarray:
        """``T_c_cs`` (4, 4) of one pair as the loop's first step estimates it (no tracked step);
        ``keyframe``: ``(rgb, T_c_k)`` — an image of the scene from ``T_c_k`` (4, 4) in the current
        camera's frame, as odometry knows it — or None. The contraction diagnostic's view."""
        self.set_desired(Observation(rgb=desired_rgb))
        if keyframe is not None and self.keyframes is not None:
            rgb, T_c_k = keyframe
            self.keyframes.keep_only(self.refiner.prepare(self.network.input(rgb, "keyframe")[0]), T_c_k)
        return self.estimate(current_rgb)[0]


class PosePrediction(Feature):
    """``T_c_cs`` of a network that regresses its pose directly (no maps: no stage applies)."""

    def __init__(self, network):
        self.network = network

    def set_desired(self, desired: Observation) -> None:
        self.network.set_desired(desired.rgb)

    def measure(self, current: Observation) -> Measurement:
        return pose_measurement(self.network.predict(current.rgb))


class CNNController(FeatureController):
    """The paper's controller: PBVS on the network's ``T_c_cs`` from the two images only.

    ``CNNController(settings=None, **overrides)``: a
    :class:`~vs_lightning.servo.cnn.settings.CNNSettings` (or a mapping of its fields; None: its
    defaults) with ``overrides`` of its fields on top (nested groups as mappings), e.g.
    ``CNNController(ckpt="shipped", photometric={"iterations": 0})``."""

    name = "cnn"
    needs = frozenset({NEEDS_IMAGES})

    def __init__(self, settings: CNNSettings | Mapping[str, Any] | None = None, **overrides):
        from vs_lightning.models.release import resolve_checkpoint
        from vs_lightning.servo.cnn.network import load_network

        s = self.settings = cnn_settings(settings, overrides)
        try:  # ckpt=auto: the pipeline's checkpoint, else the shipped model (and say which)
            path, self.checkpoint_source = resolve_checkpoint(s.ckpt, default=s.pipeline_ckpt)
        except VSLightningError as exc:
            raise VSLightningError(f"controller.ckpt: {exc}") from None
        self.checkpoint, self.backend = str(path), s.backend
        task = pbvs_task("cnn", s.gain, s.stop_translation_m, s.stop_rotation_deg, s.stop_patience, s.max_step_m,
                         s.max_step_deg)
        self.network = load_network(path, s.backend, s.device, s.threads)
        if self.network.split:
            keyframes = s.keyframe_depth if s.keyframe_depth.enabled else None
            feature = CNNPose(self.network, s.photometric, s.tracking, keyframes)
        else:
            for on, setting in ((s.photometric.iterations > 0, "controller.photometric.iterations=0"),
                                (s.keyframe_depth.enabled, "controller.keyframe_depth.enabled=false")):
                if on:
                    raise VSLightningError(f"controller: {path} holds a network that regresses its pose without "
                                           f"maps; set {setting} (the direct refinement and keyframe depth need "
                                           "the rigid network, model=flownetc_rigid)")
            feature = PosePrediction(self.network)
        super().__init__(feature, task)
