"""Shared test fixtures.

SAPIEN compiles its Vulkan pipelines once per process (≈ 9 s on lavapipe), so renderers are
module- or session-scoped where tests allow it.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

from vs_lightning.servo.cnn import settings as _cnn_settings  # noqa: F401 - stores controller/cnn_settings (compose)

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")
# the CNN controller's ONNX graphs are cached by checkpoint content: keep the tests' out of ~/.cache
os.environ.setdefault("VS_LIGHTNING_CACHE", tempfile.mkdtemp(prefix="vs_lightning_test_cache_"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def one_torch_thread():
    """The test machines have 2 shared cores: 2 OpenMP threads under contention spin and
    run 10-50x slower than one, so torch tests use one (restored afterwards)."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
