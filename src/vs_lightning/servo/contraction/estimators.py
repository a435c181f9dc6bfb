"""What the contraction diagnostic measures: the network (any backend), the servo loop's own
estimator on single pairs (:class:`PipelinePairs`), or a reference (:class:`NoMotionEstimator`:
ratio 1; :class:`OracleEstimator`: ratio 0)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["ESTIMATORS", "NoMotionEstimator", "OracleEstimator", "make_estimator", "PipelinePairs"]

ESTIMATORS = ("cnn", "oracle", "zero")


# ----------------------------------------------------------------------------------------------
# reference estimators


class NoMotionEstimator:
    """Always answers "the desired camera is where I am": ``T_c_cs = I`` (error ratio 1, gain 0);
    a :class:`~vs_lightning.models.estimator.RelativePoseEstimator` that ignores its images."""

    name = "zero"
    needs_truth = False
    image_size = (0, 0)  # any: the images are not read

    def set_desired(self, desired_rgb: np.ndarray) -> None:
        pass

    def predict_pose(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def predict(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        return np.eye(4)

    def predict_pose_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        return np.tile(self.predict_pose(None), (len(currents), 1))

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 4, 4) float64 identities for N image pairs."""
        return np.tile(np.eye(4), (len(currents), 1, 1))


class OracleEstimator:
    """Returns the true ``T_c_cs`` it is handed (error ratio 0): the upper bound of any estimator.

    It declares ``needs_truth = True``, so :func:`contraction_diagnostic` passes ``truth``;
    it ignores the images.
    """

    name = "oracle"
    needs_truth = True

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray], *,
                      truth: np.ndarray) -> np.ndarray:
        """(N, 4, 4) float64 copy of ``truth`` (the true ``T_c_cs`` of each pair)."""
        truth = np.asarray(truth, dtype=np.float64)
        if truth.shape != (len(currents), 4, 4):
            raise VSLightningError(f"oracle: truth of shape {truth.shape} for {len(currents)} image pairs")
        return truth.copy()


def make_estimator(kind: str, ckpt: str | None = None, device: str = "cpu", backend: str = "torch",
                   photometric: dict | None = None, keyframe_mm: float = 0.0, keyframe_settings: dict | None = None):
    """``"cnn"`` (the network of ``ckpt`` on ``backend`` — ``torch``: the eager
    :class:`~vs_lightning.models.estimator.PoseEstimator` on ``device``, one batch per view; ``onnx``
    or ``onnx_int8``: the servo loop's graphs — as a
    :class:`~vs_lightning.models.estimator.RelativePoseEstimator`), ``"oracle"``
    (:class:`OracleEstimator`) or ``"zero"`` (:class:`NoMotionEstimator`).
    ``photometric``: the direct refinement (``controller.photometric``'s fields; ``iterations`` 0:
    the network's own estimate). ``keyframe_mm`` > 0: the loop's keyframe depth too, its keyframes
    this far away, with any other ``controller.keyframe_depth`` field from ``keyframe_settings``.
    With either, each pair is estimated by the servo loop's own pipeline
    (:class:`~vs_lightning.servo.cnn.controller.CNNPose`, as its first step: :class:`PipelinePairs`)."""
    if kind == "zero":
        return NoMotionEstimator()
    if kind == "oracle":
        return OracleEstimator()
    if kind != "cnn":
        raise VSLightningError(f"estimator={kind!r}: expected one of {list(ESTIMATORS)}")
    if str(ckpt) != "shipped" and (not ckpt or not Path(str(ckpt)).expanduser().is_file()):
        raise VSLightningError(
            f"ckpt={ckpt!r}: checkpoint not found. Train one with `python train.py` (or `dvc repro train`; "
            "the pipeline writes outputs/train/checkpoints/best.ckpt), or pass ckpt=PATH or ckpt=shipped "
            "(estimator=oracle or estimator=zero need none)")
    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.models.release import resolve_checkpoint
    from vs_lightning.servo.cnn.network import load_network

    refiner = DirectRefiner.from_settings(photometric, "photometric")
    path, _ = resolve_checkpoint(str(ckpt), announce=False)
    network = load_network(path, backend, device, threads=1)
    if not refiner.iterations and not keyframe_mm > 0:
        return network
    if not network.split:
        raise VSLightningError(f"photometric.iterations / keyframe_mm: {ckpt} is not a rigid-flow network (the "
                               "refinement and keyframe depth need its maps: model=flownetc_rigid)")
    keyframes = None
    if keyframe_mm > 0:
        import dataclasses

        from vs_lightning.servo.cnn.keyframes import KeyframeDepth

        fields = {**dict(keyframe_settings or {}), "enabled": True, "baseline_mm": float(keyframe_mm)}
        unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(KeyframeDepth)})
        if unknown:
            raise VSLightningError(f"keyframe_depth: unknown setting(s) {', '.join(unknown)}; expected "
                                   f"{', '.join(f.name for f in dataclasses.fields(KeyframeDepth))}")
        keyframes = KeyframeDepth(**fields)
    return PipelinePairs(network, refiner, keyframes)


class PipelinePairs:
    """The servo loop's estimator, one pair at a time (:meth:`CNNPose.estimate_pair
    <vs_lightning.servo.cnn.controller.CNNPose.estimate_pair>`: its first step, no tracked steps),
    with the keyframe depth when ``keyframes`` is given. ``predict_batch(currents, desireds,
    keyframes=)``: ``keyframes[i]`` is ``(rgb, T_c_k)`` — a uint8 (H, W, 3) image of pair ``i``'s
    scene from a camera at ``T_c_k`` (4, 4) in the current camera's frame — or None."""

    def __init__(self, network, refiner, keyframes=None):
        from vs_lightning.servo.cnn.controller import CNNPose
        from vs_lightning.servo.cnn.tracking import TrackingSchedule

        self.pipeline = CNNPose(network, refiner, TrackingSchedule(network_every=1), keyframes)
        self.keyframes, self.image_size = keyframes, network.image_size
        #: pairs given a keyframe, and of them those whose depth it rescaled (the rest: flat images)
        self.with_keyframe, self.rescaled = 0, 0

    def predict_batch(self, currents, desireds, keyframes=None) -> np.ndarray:
        """``(N, 4, 4)`` float64 ``T_c_cs`` of N pairs (see the class docstring)."""
        keyframes = [None] * len(currents) if keyframes is None else keyframes
        if not len(currents) == len(desireds) == len(keyframes):
            raise VSLightningError(f"predict_batch: {len(currents)} current images, {len(desireds)} desired images "
                                   f"and {len(keyframes)} keyframes")
        out = []
        for c, d, k in zip(currents, desireds, keyframes):
            out.append(self.pipeline.estimate_pair(c, d, k))
            if k is not None and self.keyframes is not None:
                self.with_keyframe += 1
                self.rescaled += self.keyframes.rescaled
        return np.stack(out) if out else np.zeros((0, 4, 4))
