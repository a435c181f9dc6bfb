"""The CNN pipeline's backend: where the network runs, and nothing else.

Every backend loads one checkpoint and gives the same interface — ``input(rgb, what)`` (the
preprocessed ``(1, 3, H, W)`` float32 input), ``encode(x)`` (an image's encoder features, once per
episode for the desired image), ``maps(x, desired_features)`` (flow, inverse depth, confidence:
``(B, ·, h, w)`` float32, row 0 (current, desired), from a symmetric network row 1 (desired,
current)), ``solver`` (the rigid solve's settings, the learned focal among them) and ``split``
(whether the network solves its pose from maps) — so the solve, the refinement, the keyframe
depth and the tracked steps above it (:mod:`vs_lightning.servo.cnn.controller`) are written once
and every backend runs the same controller:

* ``onnx``: ONNX Runtime, float graphs (:class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator`);
* ``onnx_int8``: the same graphs with int8 convolutions (:mod:`vs_lightning.servo.cnn.int8`);
* ``torch``: the eager network on any ``device`` (:class:`~vs_lightning.models.estimator.PoseEstimator`).
"""
from __future__ import annotations

from pathlib import Path

from vs_lightning.errors import VSLightningError

__all__ = ["BACKENDS", "load_network"]

#: the CNN controller's inference paths (``controller.backend``)
BACKENDS = ("onnx", "onnx_int8", "torch")


def load_network(path: str | Path, backend: str = "onnx", device: str = "cpu", threads: int = 1):
    """The network of the checkpoint ``path`` on ``backend`` (:data:`BACKENDS`); ``device``: the torch
    backend's; ``threads``: the CPU threads of one inference (one: the render and the network alternate)."""
    if backend not in BACKENDS:
        raise VSLightningError(f"controller.backend={backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend != "torch" and device != "cpu":
        raise VSLightningError(f"controller.device={device!r}: the onnx backend runs on the CPU; "
                               "use controller.backend=torch for another device")
    if backend == "onnx":
        from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

        return OnnxPoseEstimator.from_checkpoint(path, threads=int(threads))
    if backend == "onnx_int8":
        from vs_lightning.servo.cnn.int8 import load_int8_estimator

        return load_int8_estimator(path, threads=int(threads))
    import torch

    torch.set_num_threads(int(threads))  # one thread: 2 threads spin under load
    from vs_lightning.models.estimator import PoseEstimator

    return PoseEstimator.from_checkpoint(path, device=device)
