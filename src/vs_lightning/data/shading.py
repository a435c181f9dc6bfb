"""Random light pools and shadows on training images: a change of light that is not a motion.

Why: under moved lamps the shipped network's estimate at the goal is 5–13 mm (docs/history.md,
rounds 8–9): the pools of light and the shadow edges that move with the lamps are real image
structure that moves, and the flow follows them. The renderer's relit twins show the network such
pairs, but only ≈ 4 % of the training pairs are twins. This transform puts a random shading field
on any training image — each image of a pair drawn independently, so the two images of a pair
see different "lamps" while the geometry, the flow and the pose label stay the same.

A field is the product of 1–3 elements, each either

- a **pool** of light: an ellipse (semi-axes 10–50 % of the image width, any orientation, its
  centre anywhere up to 20 % outside the image) that brightens by a gain 1 + g (g in 0.3–1.0),
  strongest at its centre (a spot lamp's cone), with a soft rim 0.5–6 px wide;
- a **shadow**: the same shape, or a half-plane with a straight edge, darkening by 1 − g
  (g in 0.2–0.6), with the same kind of soft edge;

and the pool's light is slightly tinted (each channel's gain within ±10 %). The image is
multiplied by the field and clipped to [0, 1].

Shapes: ``(H, W, 3)`` float32 RGB in [0, 1] in and out (the loader's image before FlowNet's mean
subtraction, after the colour jitter); draws from a ``torch.Generator``, so item ``index`` of
epoch ``e`` gets the same field whatever the number of workers (as the colour jitter does).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from vs_lightning.errors import VSLightningError

__all__ = ["RandomShading"]


def _uniform(gen: torch.Generator | None, lo: float, hi: float) -> float:
    return lo + (hi - lo) * float(torch.rand(1, generator=gen))


class RandomShading:
    """``RandomShading(fraction)(image, generator) -> image``: with probability ``fraction`` the
    image gets a random field of light pools and shadows (module docstring), else it is
    returned unchanged (the same array)."""

    def __init__(self, fraction: float) -> None:
        f = float(fraction)
        if not 0.0 <= f <= 1.0:
            raise VSLightningError(f"data.shading_fraction={fraction!r}: expected a fraction in [0, 1]")
        self.fraction = f

    @property
    def enabled(self) -> bool:
        return self.fraction > 0

    def field(self, height: int, width: int, gen: torch.Generator | None = None) -> np.ndarray:
        """A random gain field ``(H, W, 3)`` float32 (1 = unchanged)."""
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        gain = np.ones((height, width, 3), np.float32)
        for _ in range(1 + int(torch.randint(3, (1,), generator=gen))):
            cx = _uniform(gen, -0.2, 1.2) * width
            cy = _uniform(gen, -0.2, 1.2) * height
            soft = _uniform(gen, 0.5, 6.0)
            shadow = float(torch.rand(1, generator=gen)) < 0.5
            half_plane = shadow and float(torch.rand(1, generator=gen)) < 0.5
            angle = _uniform(gen, 0.0, math.pi)
            c, s = math.cos(angle), math.sin(angle)
            x, y = (u - cx) * c + (v - cy) * s, -(u - cx) * s + (v - cy) * c
            if half_plane:  # a straight shadow edge through (cx, cy)
                dist, radial = x, np.zeros_like(x)
            else:
                a = _uniform(gen, 0.1, 0.5) * width
                b = a * _uniform(gen, 0.4, 1.0)
                r = np.sqrt((x / a) ** 2 + (y / b) ** 2)
                dist, radial = (r - 1.0) * b, np.minimum(r, 1.0)
            inside = 1.0 / (1.0 + np.exp(np.clip(dist / soft, -30.0, 30.0)))  # 1 inside, soft rim
            if shadow:
                g = _uniform(gen, 0.2, 0.6)
                gain *= (1.0 - g * inside)[..., None]
            else:
                g = _uniform(gen, 0.3, 1.0)
                tint = np.array([_uniform(gen, 0.9, 1.1) for _ in range(3)], np.float32)
                cone = inside * (1.0 - 0.5 * radial ** 2)  # brightest at the lamp's centre
                gain *= 1.0 + g * cone[..., None] * tint
        return gain.astype(np.float32, copy=False)

    def __call__(self, image: np.ndarray, generator: torch.Generator | None = None) -> np.ndarray:
        if not self.enabled or float(torch.rand(1, generator=generator)) >= self.fraction:
            return image
        out = image * self.field(image.shape[0], image.shape[1], generator)
        return np.clip(out, 0.0, 1.0, out=out)

    def __repr__(self) -> str:
        return f"RandomShading(fraction={self.fraction})"
