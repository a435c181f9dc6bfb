"""Data: the 7-Scenes-format files, layout and pair dataset, the LightningDataModule, augmentation.

Kept light: submodules (which import torch, cv2, lightning) load on first attribute access.

- :mod:`vs_lightning.data.files`: readers (``read_color``, ``read_depth``, ``read_pose``,
  ``read_split``, ``load_intrinsics``), their validation, writers.
- :mod:`vs_lightning.data.layout`: scenes, splits, sequences, frames (``list_scenes``,
  ``resolve_scenes``, ``load_sequence``, ``frame_path``).
- :mod:`vs_lightning.data.pairs`: ``SevenScenesPairs``, ``preprocess_image``, ``num_pairs``.
- :mod:`vs_lightning.data.datamodule`: ``PairDataModule``, ``PairSampler``.
- :mod:`vs_lightning.data.transforms`: ``PairColorJitter``.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "SevenScenesPairs": "pairs",
    "num_pairs": "pairs",
    "preprocess_image": "pairs",
    "denormalize_image": "pairs",
    "FLOWNET_MEAN_RGB": "pairs",
    "read_color": "files",
    "read_depth": "files",
    "read_depth_raw": "files",
    "read_pose": "files",
    "read_split": "files",
    "load_intrinsics": "files",
    "list_scenes": "layout",
    "resolve_scenes": "layout",
    "load_sequence": "layout",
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
