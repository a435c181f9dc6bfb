"""Synthetic frames that compress and decode like real 7-Scenes PNGs (for the decoder and loader
benchmarks, and the decoder tests).

A flat or uniformly random image is the wrong stand-in: zlib inflates a flat image almost for
free and stores pure noise nearly raw, so either makes PNG decoding look faster or slower than
it is. Real frames are photos (smooth shading, edges, sensor noise) and Kinect depth (piecewise
smooth surfaces in millimetres, depth-dependent noise, 65535 holes at edges and on dark or
shiny surfaces). Both are written by ``cv2.imwrite`` with its default compression, as the
7-Scenes PNGs (and ``vs_lightning.data.files.write_color`` / ``write_depth``) are.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["camera_like_rgb", "kinect_like_depth_mm"]


def camera_like_rgb(rng: np.random.Generator, hw: tuple[int, int] = (480, 640)) -> np.ndarray:
    """H×W×3 uint8 RGB: smooth colour blobs + mid-frequency texture + edges + sensor noise."""
    h, w = hw
    low = rng.uniform(0, 255, size=(h // 32 + 1, w // 32 + 1, 3)).astype(np.float32)
    img = cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC)
    mid = rng.uniform(-40, 40, size=(max(h // 4, 1), max(w // 4, 1), 3)).astype(np.float32)
    img += cv2.resize(mid, (w, h), interpolation=cv2.INTER_LINEAR)
    for _ in range(6):  # object edges: a few flat-shaded rectangles
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        y1, x1 = min(h, y0 + int(rng.integers(h // 8 + 1, h // 2 + 2))), min(w, x0 + int(rng.integers(w // 8 + 1, w // 2 + 2)))
        img[y0:y1, x0:x1] = 0.5 * img[y0:y1, x0:x1] + rng.uniform(0, 128, size=3).astype(np.float32)
    img += rng.normal(0, 6, size=(h, w, 3)).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def kinect_like_depth_mm(rng: np.random.Generator, hw: tuple[int, int] = (480, 640)) -> np.ndarray:
    """H×W uint16 millimetres of a box-shaped room with objects, as a Kinect sees it."""
    h, w = hw
    f = 585.0 * w / 640.0  # 7-Scenes' focal length, scaled
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = (u - w / 2) / f, (v - h / 2) / f  # ray directions (z = 1)
    back = rng.uniform(2.5, 4.0)
    z = np.full((h, w), back)
    floor_y, side_x = rng.uniform(0.8, 1.4), rng.uniform(-2.0, -1.2)
    with np.errstate(divide="ignore", invalid="ignore"):
        for plane in (np.where(y > 0, floor_y / y, np.inf), np.where(x < 0, side_x / x, np.inf)):
            z = np.minimum(z, plane)
        for _ in range(3):  # boxes: fronto-parallel faces at random depths
            zb = rng.uniform(0.8, 2.2)
            cx, cy, sx, sy = rng.uniform(-0.4, 0.4), rng.uniform(-0.2, 0.4), rng.uniform(0.1, 0.3), rng.uniform(0.1, 0.3)
            inside = (np.abs(x * zb - cx) < sx) & (np.abs(y * zb - cy) < sy)
            z = np.where(inside, np.minimum(z, zb), z)
    mm = z * 1000.0 + rng.normal(0, 1, size=(h, w)) * 1.5 * z ** 2  # Kinect noise grows with z²
    out = np.clip(np.round(mm), 1, 65534).astype(np.uint16)
    edges = cv2.Canny(cv2.convertScaleAbs(out, alpha=0.06), 20, 60) > 0
    holes = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    holes |= rng.random((h, w)) < 0.02
    out[holes] = 65535  # 7-Scenes' invalid marker
    return out
