"""TEMPORARY stand-in (the data refactor brings the real vs_lightning.camera)."""
from __future__ import annotations

import numpy as np


def normalize_pixels(uv, K):
    u, v = uv[..., 0], uv[..., 1]
    return np.stack([(u - K[..., 0, 2]) / K[..., 0, 0], (v - K[..., 1, 2]) / K[..., 1, 1]], axis=-1)


def backproject_pixels(uv, depth, K):
    xy = normalize_pixels(uv, K)
    return np.stack([xy[..., 0] * depth, xy[..., 1] * depth, depth], axis=-1)
