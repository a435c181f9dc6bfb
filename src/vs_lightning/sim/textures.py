"""Procedural textures (vectorised numpy), seeded.

Every texture is an (S, S, 3) uint8 RGB image that tiles seamlessly (all families are built
from periodic functions / wrapped noise), so a mesh can repeat it at a chosen metric scale.

Seed spaces
-----------
Training scenes and evaluation (VSSD) scenes must never share a texture. Every generator
draws from :func:`texture_rng`, whose stream is ``SeedSequence([domain, index])`` with a
fixed, distinct ``domain`` per split (``TRAIN_DOMAIN`` vs ``EVAL_DOMAIN``). Different domains
give independent streams, so no training texture can equal an evaluation one.
"""
from __future__ import annotations

import numpy as np

TRAIN_DOMAIN = 0x7EA1  # seed-space tag of the training-data renderer
EVAL_DOMAIN = 0xE7A1  # seed-space tag of the evaluation (VSSD) scenes

FAMILIES = ("noise", "stripes", "bricks", "wood", "tiles", "checker", "marble", "dots", "plain")


def texture_rng(domain: int, index: int) -> np.random.Generator:
    """Random generator for texture ``index`` in seed space ``domain`` (see module docstring)."""
    return np.random.default_rng(np.random.SeedSequence([int(domain), int(index)]))


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.arange(size, dtype=np.float32) / size
    return np.meshgrid(u, u, indexing="xy")


def periodic_noise(rng: np.random.Generator, size: int, octaves: int = 5, base: int = 4) -> np.ndarray:
    """Tileable fractal value noise in [0, 1], shape (size, size)."""
    out = np.zeros((size, size), dtype=np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = base * 2**o
        if cells > size:
            break
        lattice = rng.random((cells, cells), dtype=np.float32)
        # bilinear interpolation on a wrapped lattice (smoothstep weights): tileable
        coord = np.arange(size, dtype=np.float32) * cells / size
        i0 = np.floor(coord).astype(np.int64)
        f = coord - i0
        f = f * f * (3 - 2 * f)
        i1 = (i0 + 1) % cells
        a = lattice[np.ix_(i0, i0)]
        b = lattice[np.ix_(i0, i1)]
        c = lattice[np.ix_(i1, i0)]
        d = lattice[np.ix_(i1, i1)]
        fy, fx = f[:, None], f[None, :]
        layer = (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy
        out += amp * layer
        total += amp
        amp *= 0.5
    return out / total


def _palette(rng: np.random.Generator, n: int, saturation: float = 0.7) -> np.ndarray:
    """n random RGB colours in [0, 1], shape (n, 3)."""
    base = rng.random(3)
    cols = []
    for _ in range(n):
        c = np.clip(base * (1 - saturation) + rng.random(3) * saturation, 0.02, 0.98)
        cols.append(c)
    return np.asarray(cols, dtype=np.float32)


def _mix(t: np.ndarray, c0: np.ndarray, c1: np.ndarray) -> np.ndarray:
    return c0[None, None, :] * (1 - t[..., None]) + c1[None, None, :] * t[..., None]


def make_texture(family: str, rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Make one texture of the given family.

    Args:
        family: one of :data:`FAMILIES`.
        rng: random generator (use :func:`texture_rng` to stay in a seed space).
        size: edge length in pixels (power of two recommended).

    Returns:
        (size, size, 3) uint8 RGB, tileable.
    """
    from vs_lightning.errors import VSLightningError

    x, y = _grid(size)
    c = _palette(rng, 3)
    n = periodic_noise(rng, size)
    if family == "noise":
        img = _mix(n, c[0], c[1])
    elif family == "stripes":
        k = int(rng.integers(2, 12))
        ang = rng.integers(0, 3)
        coord = x if ang == 0 else (y if ang == 1 else (x + y))
        t = 0.5 + 0.5 * np.sin(2 * np.pi * k * coord + 2.0 * n)
        img = _mix(t, c[0], c[1])
    elif family == "bricks":
        rows = int(rng.integers(4, 12))
        cols = max(1, rows // 2)
        yy = y * rows
        row = np.floor(yy)
        xx = x * cols + 0.5 * (row % 2)
        fx, fy = xx - np.floor(xx), yy - row
        mortar = (fx < 0.05) | (fy < 0.08)
        brick_id = (np.floor(xx) % cols) * 31 + row * 17
        shade = 0.75 + 0.25 * np.sin(brick_id * 12.9898) ** 2
        img = c[0][None, None] * shade[..., None] * (0.8 + 0.2 * n[..., None])
        img[mortar] = c[2] * 0.5 + 0.5
    elif family == "wood":
        k = float(rng.uniform(6, 20))
        t = 0.5 + 0.5 * np.sin(2 * np.pi * (k * x + 3.0 * n))
        t = t**3
        img = _mix(t, c[0] * 0.6, c[0])
    elif family == "tiles":
        k = int(rng.integers(3, 10))
        fx, fy = (x * k) % 1.0, (y * k) % 1.0
        grout = (fx < 0.06) | (fy < 0.06)
        tid = np.floor(x * k) * 7 + np.floor(y * k) * 13
        pick = (np.sin(tid * 78.233) * 43758.5453) % 1.0
        img = np.where((pick < 0.5)[..., None], c[0][None, None], c[1][None, None]) * (0.9 + 0.1 * n[..., None])
        img[grout] = c[2] * 0.3
    elif family == "checker":
        k = int(rng.integers(2, 10))
        t = ((np.floor(x * k) + np.floor(y * k)) % 2).astype(np.float32)
        img = _mix(0.15 * n + 0.85 * t, c[0], c[1])
    elif family == "marble":
        t = 0.5 + 0.5 * np.sin(2 * np.pi * (2 * x + 2 * y) + 8.0 * n)
        img = _mix(t**0.5, c[0], np.array([0.95, 0.95, 0.95], np.float32))
    elif family == "dots":
        k = int(rng.integers(3, 10))
        fx, fy = (x * k) % 1.0 - 0.5, (y * k) % 1.0 - 0.5
        r = np.sqrt(fx**2 + fy**2)
        t = (r < rng.uniform(0.15, 0.4)).astype(np.float32)
        img = _mix(t, c[0], c[1]) * (0.9 + 0.1 * n[..., None])
    elif family == "plain":
        # weakly textured: a flat colour with faint low-frequency variation
        img = c[0][None, None] * (0.95 + 0.05 * n[..., None])
    else:
        raise VSLightningError(f"unknown texture family {family!r}; expected one of {FAMILIES}")
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def random_texture(rng: np.random.Generator, size: int = 256, families=FAMILIES,
                   weights=None) -> tuple[str, np.ndarray]:
    """Pick a family (optionally weighted) and make a texture; returns ``(family, image)``."""
    families = tuple(families)
    p = None if weights is None else np.asarray(weights, dtype=np.float64) / np.sum(weights)
    fam = families[int(rng.choice(len(families), p=p))]
    return fam, make_texture(fam, rng, size)
