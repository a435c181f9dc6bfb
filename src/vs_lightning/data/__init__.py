"""Data: the 7-Scenes-format reader and pair dataset, the LightningDataModule, augmentation.

Kept light: submodules (which import torch, cv2, lightning) load on first attribute access.

- :mod:`vs_lightning.data.seven_scenes`: ``SevenScenesPairs``, ``preprocess_image``, readers
  (``read_color``, ``read_depth``, ``read_pose``, ``read_split``), writers, intrinsics.
- :mod:`vs_lightning.data.datamodule`: ``PairDataModule``, ``PairSampler``.
- :mod:`vs_lightning.data.transforms`: ``PairColorJitter``.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "SevenScenesPairs": "seven_scenes",
    "preprocess_image": "seven_scenes",
    "denormalize_image": "seven_scenes",
    "FLOWNET_MEAN_RGB": "seven_scenes",
    "Intrinsics": "seven_scenes",
    "read_color": "seven_scenes",
    "read_depth": "seven_scenes",
    "read_depth_raw": "seven_scenes",
    "read_pose": "seven_scenes",
    "read_split": "seven_scenes",
    "load_intrinsics": "seven_scenes",
    "PairDataModule": "datamodule",
    "PairSampler": "datamodule",
    "PairColorJitter": "transforms",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vs_lightning.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_LAZY))
