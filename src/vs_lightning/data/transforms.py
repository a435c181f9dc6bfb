"""Photometric augmentation for image pairs.

:class:`PairColorJitter` is torchvision's ``ColorJitter``: the same argument checking
(done by ``torchvision.transforms.ColorJitter`` itself), parameter ranges, random order
of the four adjustments and the same formulas as ``torchvision.transforms.functional``'s
``adjust_brightness/contrast/saturation/hue`` (checked against them in the tests), with
two differences:

- it takes an optional ``torch.Generator``, so the dataset can draw the jitter of item
  ``index`` in epoch ``e`` from a generator seeded by ``(seed, e, index)`` —
  reproducible whatever the number of workers or ranks;
- it runs on H×W×3 float32 numpy images in [0, 1] with numpy/cv2, single threaded:
  torch's per-op thread pool made the tensor version ~25× slower on a busy 2-core machine
  when the loader ran in the main process.

It is applied after the resize (so on the small image) and before FlowNet's mean
subtraction; the two images of a pair are jittered independently (two calls).
"""

from __future__ import annotations

from typing import Any, Mapping

import cv2
import numpy as np
import torch

from vs_lightning.errors import VSLightningError

__all__ = ["PairColorJitter"]

_KEYS = ("brightness", "contrast", "saturation", "hue")


class PairColorJitter:
    """``ColorJitter(brightness, contrast, saturation, hue)`` with an explicit generator."""

    def __init__(self, brightness: Any = 0.0, contrast: Any = 0.0, saturation: Any = 0.0,
                 hue: Any = 0.0) -> None:
        from torchvision.transforms import ColorJitter

        try:
            ref = ColorJitter(brightness=_plain(brightness), contrast=_plain(contrast),
                              saturation=_plain(saturation), hue=_plain(hue))
        except (TypeError, ValueError) as exc:
            raise VSLightningError(
                f"data.jitter={dict(brightness=brightness, contrast=contrast, saturation=saturation, hue=hue)}: "
                f"{exc}; expected ColorJitter values (a factor ≥ 0, hue in [0, 0.5], or [min, max])"
            ) from None
        # Ranges (or None for "off"), exactly as torchvision computes them.
        self.brightness = _active(ref.brightness, 1.0)
        self.contrast = _active(ref.contrast, 1.0)
        self.saturation = _active(ref.saturation, 1.0)
        self.hue = _active(ref.hue, 0.0)

    @classmethod
    def from_config(cls, spec: Mapping[str, Any] | None) -> "PairColorJitter":
        if spec is None:
            return cls()
        try:
            values = dict(spec)
        except (TypeError, ValueError):
            raise VSLightningError(f"data.jitter={spec!r}: expected a mapping with keys "
                                   f"{list(_KEYS)}") from None
        unknown = set(values) - set(_KEYS)
        if unknown:
            raise VSLightningError(f"data.jitter: unknown keys {sorted(unknown)}; expected only "
                                   f"{list(_KEYS)}")
        return cls(**{k: (0.0 if v is None else v) for k, v in values.items()})

    @property
    def enabled(self) -> bool:
        return any(r is not None for r in (self.brightness, self.contrast, self.saturation, self.hue))

    def sample(self, generator: torch.Generator | None = None):
        """(order, b, c, s, h) like ``ColorJitter.get_params``; factors are None when off."""
        order = torch.randperm(4, generator=generator).tolist()

        def draw(r):
            if r is None:
                return None
            return float(torch.empty(1).uniform_(r[0], r[1], generator=generator))

        return order, draw(self.brightness), draw(self.contrast), draw(self.saturation), draw(self.hue)

    def __call__(self, img: np.ndarray, generator: torch.Generator | None = None) -> np.ndarray:
        """Jitter an H×W×3 float32 RGB image in [0, 1] (returns a new array)."""
        return self.apply(img, *self.sample(generator))

    @staticmethod
    def apply(img: np.ndarray, order, b: float | None, c: float | None, s: float | None,
              h: float | None) -> np.ndarray:
        """torchvision's ``adjust_brightness/contrast/saturation/hue`` formulas on H×W×3 float32
        numpy images (single threaded; cv2 for the HSV round trip)."""
        out = np.array(img, dtype=np.float32, copy=True)
        for fn_id in order:
            if fn_id == 0 and b is not None:  # blend with black
                out *= np.float32(b)
            elif fn_id == 1 and c is not None:  # blend with the mean grey level
                mean = np.float32(_gray(out).mean())
                out *= np.float32(c)
                out += np.float32((1.0 - c) * mean)
            elif fn_id == 2 and s is not None:  # blend with the grey image
                gray = _gray(out)[..., None]
                out *= np.float32(s)
                out += np.float32(1.0 - s) * gray
            elif fn_id == 3 and h is not None:  # rotate the hue
                hsv = cv2.cvtColor(out, cv2.COLOR_RGB2HSV)  # H in degrees [0, 360)
                hsv[..., 0] = np.mod(hsv[..., 0] + np.float32(360.0 * h), np.float32(360.0))
                out = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
            np.clip(out, 0.0, 1.0, out=out)
        return out

    # ------------------------------------------------------------------ on the batch
    def sample_params(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """The draws of :meth:`sample` as one ``(8,)`` float32 vector ``[order (4), b, c, s, h]``
        (NaN = that adjustment off), for :meth:`apply_batch`."""
        order, *factors = self.sample(generator)
        return torch.tensor([*order, *[float("nan") if f is None else f for f in factors]], dtype=torch.float32)

    @staticmethod
    def apply_batch(images: torch.Tensor, params: torch.Tensor, mean=None) -> torch.Tensor:
        """:meth:`apply` on a batch, on its device: ``images (B, 3, H, W)`` normalised network
        inputs (``[0, 1]`` minus ``mean``, FlowNet's by default), ``params (B, 8)`` from
        :meth:`sample_params`; each image gets its own factors and order. Returns new images."""
        from vs_lightning.preprocess import FLOWNET_MEAN_RGB

        m = torch.tensor(FLOWNET_MEAN_RGB if mean is None else mean, dtype=images.dtype,
                         device=images.device).view(1, 3, 1, 1)
        x = (images + m).clamp(0.0, 1.0)
        params = params.to(images.device)
        order = params[:, :4].long()
        for step in range(4):
            for fn_id in range(4):
                f = params[:, 4 + fn_id]
                sel = torch.nonzero((order[:, step] == fn_id) & ~torch.isnan(f)).flatten()
                if len(sel):
                    x[sel] = _ADJUST[fn_id](x[sel], f[sel].to(x.dtype).view(-1, 1, 1, 1)).clamp(0.0, 1.0)
        return x - m

    def __repr__(self) -> str:
        return (f"PairColorJitter(brightness={self.brightness}, contrast={self.contrast}, "
                f"saturation={self.saturation}, hue={self.hue})")


def _gray_t(x: torch.Tensor) -> torch.Tensor:
    return (0.2989 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3])


def _hue_t(x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """Rotate the hue of RGB ``x (B, 3, H, W)`` in [0, 1] by ``h (B, 1, 1, 1)`` turns, through
    HSV (the conversion OpenCV's float ``RGB2HSV`` / ``HSV2RGB`` and torchvision use)."""
    r, g, b = x[:, 0], x[:, 1], x[:, 2]
    v, _ = x.max(dim=1)
    mn, _ = x.min(dim=1)
    delta = v - mn
    sat = torch.where(v > 0, delta / v.clamp_min(1e-12), torch.zeros_like(v))
    safe = delta.clamp_min(1e-12)
    hue = torch.where(v == r, (g - b) / safe, torch.where(v == g, 2.0 + (b - r) / safe, 4.0 + (r - g) / safe))
    hue = torch.where(delta > 0, hue, torch.zeros_like(hue)) / 6.0
    hue = torch.remainder(hue + h[:, 0], 1.0)
    i = torch.floor(hue * 6.0)
    f = hue * 6.0 - i
    p, q, t = v * (1 - sat), v * (1 - sat * f), v * (1 - sat * (1 - f))
    i = i.long() % 6
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)]
    out = torch.zeros_like(x)
    for k, (rr, gg, bb) in enumerate(rgb):
        mask = (i == k).unsqueeze(1)
        out = torch.where(mask, torch.stack([rr, gg, bb], dim=1), out)
    return out


_ADJUST = (
    lambda x, f: x * f,  # brightness: blend with black
    lambda x, f: x * f + (1 - f) * _gray_t(x).mean(dim=(1, 2, 3), keepdim=True),  # contrast
    lambda x, f: x * f + (1 - f) * _gray_t(x),  # saturation: blend with the grey image
    _hue_t,
)


def _gray(img: np.ndarray) -> np.ndarray:
    """torchvision's ``rgb_to_grayscale`` weights (0.2989, 0.587, 0.114)."""
    return (np.float32(0.2989) * img[..., 0] + np.float32(0.587) * img[..., 1]
            + np.float32(0.114) * img[..., 2])


def _plain(v: Any) -> Any:
    """OmegaConf ListConfig → list; numbers unchanged."""
    if isinstance(v, (int, float)) or v is None:
        return 0.0 if v is None else v
    try:
        return [float(x) for x in v]
    except TypeError:
        return v


def _active(r, identity: float):
    """torchvision stores None or a (lo, hi) range; treat the identity range as off."""
    if r is None:
        return None
    lo, hi = float(r[0]), float(r[1])
    if lo == hi == identity:
        return None
    return (lo, hi)
