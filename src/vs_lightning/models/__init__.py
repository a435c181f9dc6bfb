"""Networks, losses, the LightningModule and inference helpers.

Kept light: importing ``vs_lightning.models`` imports nothing heavy; the names below
are loaded on first use (PEP 562), so ``from vs_lightning.models import PoseEstimator``
pulls in torch but not Lightning or Hydra.

- :class:`~vs_lightning.models.flownet.FlowNetSPose`, :class:`~vs_lightning.models.resnet.ResNet18Pose`
- :class:`~vs_lightning.models.losses.PoseNetLoss`, :class:`~vs_lightning.models.losses.LearnedPoseLoss`
- :class:`~vs_lightning.models.module.PoseRegressor` (LightningModule; imports Lightning)
- :class:`~vs_lightning.models.estimator.PoseEstimator` (checkpoint -> ``predict(current, desired)``), one
  :class:`~vs_lightning.models.estimator.RelativePoseEstimator` (the interface the ONNX path implements too)
- :func:`~vs_lightning.models.training.train` (what ``python train.py`` runs)
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "FlowNetS": "flownet",
    "FlowNetSPose": "flownet",
    "ResNet18Pose": "resnet",
    "PoseHead": "head",
    "normalize_pose": "head",
    "PoseNetLoss": "losses",
    "LearnedPoseLoss": "losses",
    "PoseRegressor": "module",
    "PoseEstimator": "estimator",
    "RelativePoseEstimator": "estimator",
    "load_flownet_weights": "transfer",
    "train": "training",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(f"{__name__}.{_LAZY[name]}")
        value = getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_LAZY))
