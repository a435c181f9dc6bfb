"""The network's input contract, in one place and without torch (the ONNX Runtime servo path
imports only numpy and OpenCV):

H×W×3 uint8 **RGB** → resize to ``image_size = (H, W)`` with ``cv2.INTER_AREA`` (no-op if
equal) → divide by 255 → subtract FlowNet's per-channel mean :data:`FLOWNET_MEAN_RGB` →
3×H×W float32. Training (:func:`vs_lightning.data.pairs.preprocess_image`, which wraps
:func:`preprocess_array` in a tensor) and inference share it.
"""
from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from vs_lightning.errors import VSLightningError

# FlowNet's per-channel mean in RGB order, for images in [0, 1]: the PyTorch FlowNet port
# (ClementPinard/FlowNetPytorch) normalises with Normalize(mean=[0.45, 0.432, 0.411]).
# (0.411, 0.432, 0.45) is the same triple in BGR order, as used by the original Caffe FlowNet.
FLOWNET_MEAN_RGB: tuple[float, float, float] = (0.45, 0.432, 0.411)

__all__ = ["FLOWNET_MEAN_RGB", "as_hw", "resize_image", "image_to_float", "preprocess_array"]


def as_hw(image_size: Sequence[int] | None, what: str = "image_size") -> tuple[int, int] | None:
    """``(H, W)`` as two positive ints, or ``None``; a clear error naming ``what`` otherwise."""
    if image_size is None:
        return None
    try:
        h, w = (int(v) for v in image_size)
    except (TypeError, ValueError):
        raise VSLightningError(f"{what}={image_size!r}: expected [H, W], two positive ints") from None
    if h <= 0 or w <= 0:
        raise VSLightningError(f"{what}={image_size!r}: expected [H, W], two positive ints")
    return h, w


def resize_image(rgb: np.ndarray, image_size: Sequence[int] | None) -> np.ndarray:
    """Resize an H×W×C image to ``image_size = (H, W)`` with ``cv2.INTER_AREA`` (no-op if equal)."""
    hw = as_hw(image_size)
    if hw is None or tuple(rgb.shape[:2]) == hw:
        return rgb
    return cv2.resize(rgb, (hw[1], hw[0]), interpolation=cv2.INTER_AREA)


def image_to_float(rgb_uint8: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 RGB → H×W×3 float32 numpy array in [0, 1]."""
    if not isinstance(rgb_uint8, np.ndarray) or rgb_uint8.dtype != np.uint8 \
            or rgb_uint8.ndim != 3 or rgb_uint8.shape[2] != 3:
        shape = getattr(rgb_uint8, "shape", None)
        dtype = getattr(rgb_uint8, "dtype", type(rgb_uint8).__name__)
        raise VSLightningError(
            f"image: expected an H×W×3 uint8 RGB numpy array; got shape {shape}, dtype {dtype}")
    out = rgb_uint8.astype(np.float32)
    out *= np.float32(1.0 / 255.0)
    return out


def normalize_array(image01: np.ndarray, mean: Sequence[float] = FLOWNET_MEAN_RGB) -> np.ndarray:
    """H×W×3 float image in [0, 1] → 3×H×W float32 array with the per-channel mean subtracted."""
    m = np.asarray(mean, dtype=np.float32).reshape(1, 1, 3)
    return np.ascontiguousarray((np.asarray(image01, dtype=np.float32) - m).transpose(2, 0, 1))


def preprocess_array(rgb_uint8: np.ndarray, image_size: Sequence[int] | None,
                     mean: Sequence[float] = FLOWNET_MEAN_RGB) -> np.ndarray:
    """H×W×3 uint8 RGB → 3×H×W float32 network input (see the module docstring)."""
    if not isinstance(rgb_uint8, np.ndarray):
        raise VSLightningError(
            f"image: expected an H×W×3 uint8 RGB numpy array; got {type(rgb_uint8).__name__}")
    return normalize_array(image_to_float(resize_image(rgb_uint8, image_size)), mean)
