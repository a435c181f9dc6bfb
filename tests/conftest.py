"""Shared test fixtures.

SAPIEN compiles its Vulkan pipelines once per process (≈ 9 s on lavapipe), so renderers are
module- or session-scoped where tests allow it.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
