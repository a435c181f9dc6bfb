"""Where things lie in a 7-Scenes-format tree: scenes, splits, sequences, frames.

On-disk layout (the real data set, and what our synthetic renderer writes)::

    ROOT/<scene>/TrainSplit.txt            lines "sequence1" ... "sequence10"; '#' comments, blanks
    ROOT/<scene>/TestSplit.txt
    ROOT/<scene>/intrinsics.json           optional: {"fx", "fy", "cx", "cy", "width", "height"}
    ROOT/<scene>/seq-XX/frame-XXXXXX.color.png   8-bit colour (640x480 in 7-Scenes; any size accepted)
    ROOT/<scene>/seq-XX/frame-XXXXXX.depth.png   uint16 millimetres, 65535 = invalid
    ROOT/<scene>/seq-XX/frame-XXXXXX.pose.txt    4x4 camera-to-world ``T_w_c`` (whitespace separated)

Reading and checking the files themselves: :mod:`vs_lightning.data.files`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from vs_lightning.data.files import read_poses, read_split
from vs_lightning.errors import VSLightningError

__all__ = [
    "SPLIT_FILES",
    "SequenceInfo",
    "list_scenes",
    "resolve_scenes",
    "split_sequences",
    "list_frames",
    "load_sequence",
    "sequence_dir_name",
    "frame_path",
]

SPLIT_FILES = {"train": "TrainSplit.txt", "test": "TestSplit.txt"}

_FRAME_RE = re.compile(r"^frame-(\d+)\.pose\.txt$")
_SEQ_DIR_RE = re.compile(r"^seq-(\d+)$")


def sequence_dir_name(sequence: int) -> str:
    """7-Scenes sequence folder name: 1 → ``seq-01``."""
    return f"seq-{int(sequence):02d}"


def frame_path(seq_dir: str | os.PathLike, frame: int, kind: str) -> Path:
    """Path of frame ``frame`` of kind ``color`` (png), ``depth`` (png) or ``pose`` (txt)."""
    ext = {"color": "color.png", "depth": "depth.png", "pose": "pose.txt"}.get(kind)
    if ext is None:
        raise VSLightningError(f"kind={kind!r}: expected 'color', 'depth' or 'pose'")
    return Path(seq_dir) / f"frame-{int(frame):06d}.{ext}"


def checked_root(root: str | os.PathLike) -> Path:
    p = Path(root).expanduser()
    if not p.is_dir():
        raise VSLightningError(f"data root {p}: directory not found; expected a 7-Scenes-format "
                               "folder holding scene folders (e.g. chess/, fire/)")
    return p


def _looks_like_scene(d: Path) -> bool:
    try:
        names = os.listdir(d)
    except OSError:
        return False
    return any(n in SPLIT_FILES.values() or _SEQ_DIR_RE.match(n) for n in names)


def list_scenes(root: str | os.PathLike) -> list[str]:
    """Scene folders under ``root`` (non-hidden dirs holding a split file or ``seq-XX`` dirs), sorted."""
    r = checked_root(root)
    return sorted(d.name for d in r.iterdir()
                  if d.is_dir() and not d.name.startswith(".") and _looks_like_scene(d))


def resolve_scenes(root: str | os.PathLike, scenes: str | Iterable[str]) -> list[str]:
    """Normalise a scene selection: ``"all"`` (every scene dir under ``root``), a name,
    a comma-separated string, or a list of names. Unknown names raise."""
    r = checked_root(root)
    if isinstance(scenes, str):
        names = list_scenes(r) if scenes.strip().lower() == "all" else \
            [s.strip() for s in scenes.split(",") if s.strip()]
        if not names:
            raise VSLightningError(f"data root {r}: no scene folders found (scenes={scenes!r}); "
                                   "expected folders with TrainSplit.txt/TestSplit.txt and seq-XX/")
    else:
        try:
            names = [str(s) for s in scenes]
        except TypeError:
            raise VSLightningError(f"scenes={scenes!r}: expected 'all', a scene name or a list "
                                   "of scene names") from None
        if not names:
            raise VSLightningError("scenes=[]: expected 'all' or at least one scene name")
    unique = list(dict.fromkeys(names))
    for name in unique:
        if not (r / name).is_dir():
            available = list_scenes(r)
            raise VSLightningError(f"{r / name}: unknown scene {name!r}; expected one of "
                                   f"{available} (or 'all')")
    return unique


def split_sequences(scene_dir: str | os.PathLike, split: str) -> list[int]:
    """Sequence numbers of ``split`` ('train' or 'test') of a scene, checked to exist and be non-empty."""
    if split not in SPLIT_FILES:
        raise VSLightningError(f"split={split!r}: expected one of {sorted(SPLIT_FILES)}")
    d = Path(scene_dir)
    path = d / SPLIT_FILES[split]
    seqs = read_split(path)
    if not seqs:
        raise VSLightningError(f"{path}: split is empty; expected at least one 'sequenceN' line")
    for n in seqs:
        seq_dir = d / sequence_dir_name(n)
        if not seq_dir.is_dir():
            raise VSLightningError(f"{path}: names sequence{n} but {seq_dir} does not exist; "
                                   f"expected a folder {sequence_dir_name(n)}/ with frame files")
    return seqs


def list_frames(seq_dir: str | os.PathLike, require_color: bool = True) -> np.ndarray:
    """Frame numbers of a sequence (from its ``frame-*.pose.txt`` files), sorted ascending.

    With ``require_color`` every listed frame must also have its ``.color.png``.
    """
    d = Path(seq_dir)
    try:
        names = os.listdir(d)
    except OSError as exc:
        raise VSLightningError(f"{d}: could not list sequence folder ({exc.__class__.__name__})") from None
    frames = sorted(int(m.group(1)) for m in map(_FRAME_RE.match, names) if m is not None)
    if not frames:
        raise VSLightningError(f"{d}: no frame-XXXXXX.pose.txt files; expected a 7-Scenes sequence")
    if require_color:
        present = set(names)
        for f in frames:
            name = f"frame-{f:06d}.color.png"
            if name not in present:
                raise VSLightningError(f"{d / name}: colour image not found; expected one per "
                                       "pose file (an 8-bit RGB PNG)")
    return np.asarray(frames, dtype=np.int64)


@dataclass(frozen=True)
class SequenceInfo:
    """One sequence: its frames (sorted frame numbers) and validated poses ``T_w_c`` (n×4×4 float64)."""

    scene: str
    sequence: int
    path: Path
    frames: np.ndarray
    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.frames)


def load_sequence(scene_dir: str | os.PathLike, sequence: int, scene: str | None = None,
                  require_color: bool = True) -> SequenceInfo:
    """List a sequence's frames and read + validate all its poses."""
    d = Path(scene_dir) / sequence_dir_name(sequence)
    frames = list_frames(d, require_color=require_color)
    base = os.fspath(d)
    poses = read_poses([os.path.join(base, f"frame-{f:06d}.pose.txt") for f in frames])
    return SequenceInfo(scene=scene or Path(scene_dir).name, sequence=int(sequence), path=d,
                        frames=frames, poses=poses)
