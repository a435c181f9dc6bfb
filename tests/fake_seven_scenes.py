"""Tiny fake 7-Scenes trees in the real on-disk format, for tests.

Written independently of the library's writers and with the real data's quirks: split
files with '#' comments, blank lines, CRLF, trailing spaces and two-digit sequences;
pose files in Windows-style scientific notation (``9.9935108e-001``), tab separated, with
trailing tabs/spaces; uint16 depth with 65535 holes.

Every colour image is one flat colour that encodes where it came from:
``R = frame number``, ``G = sequence number``, ``B = 10 + 20 * scene position``, so a test can
read back which frame an item's image is (the values survive resizing with INTER_AREA and
the mean subtraction exactly).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping, Sequence

import cv2
import numpy as np

SPLIT_HEADER = "# fake 7-Scenes split\r\n\r\n"


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(rotvec))
    if theta < 1e-12:
        return np.eye(3)
    k = rotvec / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def smooth_poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """n camera-to-world poses along a smooth random trajectory (≈ 2 cm, 1° per frame)."""
    poses = np.zeros((n, 4, 4))
    t = rng.normal(size=3)
    R = rodrigues(rng.normal(size=3))
    v = rng.normal(size=3) * 0.02
    w = rng.normal(size=3) * 0.02
    for k in range(n):
        poses[k, :3, :3] = R
        poses[k, :3, 3] = t
        poses[k, 3, 3] = 1.0
        v = 0.8 * v + 0.2 * rng.normal(size=3) * 0.02
        w = 0.8 * w + 0.2 * rng.normal(size=3) * 0.02
        t = t + v
        R = R @ rodrigues(w)
    return poses


def pose_text(T: np.ndarray) -> str:
    """Real-7-Scenes-like text: 3-digit exponents, tabs, trailing tab + spaces."""
    def fmt(v: float) -> str:
        s = f"{v:.7e}"
        return re.sub(r"e([+-])(\d\d)$", r"e\g<1>0\2", s)

    return "".join("\t".join(fmt(v) for v in row) + "\t  \n" for row in T)


def split_text(sequences: Sequence[int]) -> str:
    body = "".join(f"sequence{n}  \r\n\r\n" if k % 2 else f"sequence{n}\r\n"
                   for k, n in enumerate(sequences))
    return SPLIT_HEADER + body + "# end\n\n"


def frame_rgb(scene_pos: int, seq: int, frame: int) -> tuple[int, int, int]:
    return frame % 256, seq, 10 + 20 * scene_pos


def write_frame(seq_dir: Path, frame: int, T: np.ndarray, rgb: tuple[int, int, int],
                hw: tuple[int, int], depth: bool = True) -> None:
    h, w = hw
    img = np.empty((h, w, 3), np.uint8)
    img[...] = rgb
    cv2.imwrite(str(seq_dir / f"frame-{frame:06d}.color.png"), img[..., ::-1].copy())
    (seq_dir / f"frame-{frame:06d}.pose.txt").write_text(pose_text(T))
    if depth:
        d = np.full((h, w), 1000 + 10 * frame, np.uint16)
        d[0, 0] = 65535
        d[-1, -1] = 0
        cv2.imwrite(str(seq_dir / f"frame-{frame:06d}.depth.png"), d)


def make_tree(root: str | Path, scenes: Mapping[str, Mapping] | None = None,
              hw: tuple[int, int] = (12, 16), seed: int = 0, depth: bool = True
              ) -> dict[tuple[str, int], np.ndarray]:
    """Write a fake tree; return the ground-truth poses ``{(scene, seq): (n, 4, 4)}``.

    ``scenes`` maps a scene name to ``{"train": [seq, ...], "test": [seq, ...],
    "frames": n or {seq: n}, "intrinsics": dict (optional), "hw": (h, w) (optional)}``.
    """
    root = Path(root)
    if scenes is None:
        scenes = {
            "chess": {"train": [1, 10], "test": [3], "frames": {1: 7, 10: 5, 3: 6}},
            "fire": {"train": [2], "test": [4], "frames": 6},
        }
    rng = np.random.default_rng(seed)
    poses: dict[tuple[str, int], np.ndarray] = {}
    for pos, (name, spec) in enumerate(scenes.items()):
        scene_dir = root / name
        scene_dir.mkdir(parents=True, exist_ok=True)
        train, test = list(spec.get("train", [])), list(spec.get("test", []))
        (scene_dir / "TrainSplit.txt").write_text(split_text(train))
        (scene_dir / "TestSplit.txt").write_text(split_text(test))
        if spec.get("intrinsics") is not None:
            import json

            (scene_dir / "intrinsics.json").write_text(json.dumps(spec["intrinsics"]))
        frames = spec.get("frames", 5)
        for seq in dict.fromkeys(train + test):
            n = frames[seq] if isinstance(frames, Mapping) else int(frames)
            seq_dir = scene_dir / f"seq-{seq:02d}"
            seq_dir.mkdir(exist_ok=True)
            P = smooth_poses(n, rng)
            poses[(name, seq)] = P
            for f in range(n):
                write_frame(seq_dir, f, P[f], frame_rgb(pos, seq, f), spec.get("hw", hw), depth)
    return poses


def decode_rgb(image_chw, mean=None) -> tuple[int, int, int]:
    """Undo the mean subtraction at pixel (0, 0) → the (R, G, B) written by :func:`frame_rgb`."""
    from vs_lightning.preprocess import FLOWNET_MEAN_RGB

    m = FLOWNET_MEAN_RGB if mean is None else mean
    px = [float(image_chw[c, 0, 0]) + m[c] for c in range(3)]
    return tuple(int(round(v * 255)) for v in px)  # type: ignore[return-value]
