"""Episode videos: each frame is current | desired | |current − desired|."""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from vs_lightning.viz.plots import abs_diff, resize, to_uint8_rgb


def _pad_even(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    return np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge") if (h % 2 or w % 2) else img


def compose_frame(current, desired, stretch: bool = False) -> np.ndarray:
    """current | desired | |current − desired| side by side (current resized to desired's size),
    padded to even height and width."""
    des = to_uint8_rgb(desired)
    cur = to_uint8_rgb(current)
    if cur.shape[:2] != des.shape[:2]:
        cur = resize(cur, *des.shape[:2])
    return _pad_even(np.concatenate([cur, des, abs_diff(cur, des, stretch)], axis=1))


def episode_video(frames_current: Sequence[np.ndarray], desired, path, fps: int = 10,
                  stretch: bool = False) -> Path:
    """Write an H.264 MP4 (imageio + imageio-ffmpeg, yuv420p) of an episode, one frame per image of
    ``frames_current``: current | desired | |current − desired| (raw difference unless
    ``stretch``). If the ffmpeg writer fails, a GIF is written next to it instead
    (``path`` with suffix ``.gif``). Returns the path actually written."""
    import imageio.v2 as iio2
    import imageio.v3 as iio

    frames = [compose_frame(f, desired, stretch) for f in frames_current]
    if not frames:
        raise ValueError("episode_video: no frames")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        try:
            writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                     pixelformat="yuv420p", macro_block_size=2, quality=8,
                                     ffmpeg_log_level="error")
            try:
                for f in frames:
                    writer.append_data(f)
            finally:
                writer.close()
            if path.stat().st_size > 0:
                return path
        except Exception as exc:  # no ffmpeg binary, codec missing, …: fall back to GIF
            warnings.warn(f"episode_video: ffmpeg writer failed ({type(exc).__name__}: {exc}); writing a GIF",
                          RuntimeWarning, stacklevel=2)
        if path.exists():
            path.unlink()
        path = path.with_suffix(".gif")
    iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return path
