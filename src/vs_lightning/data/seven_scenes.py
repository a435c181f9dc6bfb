"""Microsoft 7-Scenes reader, split parsing and the pair dataset `SevenScenesPairs`.

On-disk layout (the real data set, and what our synthetic renderer writes)::

    ROOT/<scene>/TrainSplit.txt            lines "sequence1" ... "sequence10"; '#' comments, blanks
    ROOT/<scene>/TestSplit.txt
    ROOT/<scene>/intrinsics.json           optional: {"fx", "fy", "cx", "cy", "width", "height"}
    ROOT/<scene>/seq-XX/frame-XXXXXX.color.png   8-bit colour (640x480 in 7-Scenes; any size accepted)
    ROOT/<scene>/seq-XX/frame-XXXXXX.depth.png   uint16 millimetres, 65535 = invalid
    ROOT/<scene>/seq-XX/frame-XXXXXX.pose.txt    4x4 camera-to-world ``T_w_c`` (whitespace separated)

Conventions (see ``vs_lightning.geometry``): the label of a pair (current frame i,
desired frame j) is ``T_c_cs = inv(T_w_c[i]) @ T_w_c[j]``; the pose vector is
``[tx, ty, tz, qw, qx, qy, qz]`` with ``qw >= 0``, translation in metres.

Depth: :func:`read_depth` returns float32 metres with **invalid pixels = 0**
(both the raw 65535 marker and raw 0); :func:`read_depth_raw` keeps the uint16 values.

Pose validation (done for every frame when a dataset is built, so errors surface
early): the file must hold 4 rows of 4 finite numbers, the last row must be
``[0, 0, 0, 1]`` (within ``ROTATION_TOLERANCE``) and the rotation block ``R`` must satisfy
``max|R^T R - I| < ROTATION_TOLERANCE`` (1e-3) and ``det R > 0``.
"""

from __future__ import annotations

import json
import math
import operator
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from vs_lightning.errors import VSLightningError
from vs_lightning.models.preprocess import FLOWNET_MEAN_RGB, image_to_float, normalize_array, preprocess_array, resize_image
from vs_lightning.models.preprocess import as_hw as _as_hw

__all__ = [
    "FLOWNET_MEAN_RGB",
    "DEPTH_INVALID_RAW",
    "DEPTH_SCALE_MM_PER_M",
    "ROTATION_TOLERANCE",
    "SPLIT_FILES",
    "DEFAULT_INTRINSICS",
    "Intrinsics",
    "SequenceInfo",
    "SevenScenesPairs",
    "num_pairs",
    "preprocess_image",
    "resize_image",
    "image_to_float",
    "normalize_image",
    "denormalize_image",
    "read_color",
    "read_depth",
    "read_depth_raw",
    "read_pose",
    "read_poses",
    "parse_pose_text",
    "validate_pose",
    "read_split",
    "parse_split_text",
    "list_scenes",
    "resolve_scenes",
    "split_sequences",
    "list_frames",
    "load_sequence",
    "load_intrinsics",
    "sequence_dir_name",
    "frame_path",
    "write_pose",
    "write_split",
    "write_color",
    "write_depth",
    "write_intrinsics",
]

# the network's input contract lives in vs_lightning.models.preprocess (re-exported here)

DEPTH_INVALID_RAW = 65535
DEPTH_SCALE_MM_PER_M = 1000.0
ROTATION_TOLERANCE = 1e-3
SPLIT_FILES = {"train": "TrainSplit.txt", "test": "TestSplit.txt"}

_FRAME_RE = re.compile(r"^frame-(\d+)\.pose\.txt$")
_SPLIT_LINE_RE = re.compile(r"^sequence\s*(\d+)$", re.IGNORECASE)
_SEQ_DIR_RE = re.compile(r"^seq-(\d+)$")


# --------------------------------------------------------------------------- intrinsics


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the images on disk (pixels), with their native size."""

    fx: float = 585.0
    fy: float = 585.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = 640
    height: int = 480

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None, base: "Intrinsics | None" = None,
                     source: str = "intrinsics") -> "Intrinsics":
        """Build from a mapping; missing keys come from ``base`` (default: the 7-Scenes values)."""
        base = DEFAULT_INTRINSICS if base is None else base
        if values is None:
            return base
        if not isinstance(values, Mapping):
            try:  # OmegaConf DictConfig and friends
                values = dict(values)  # type: ignore[arg-type]
            except Exception:  # noqa: BLE001
                raise VSLightningError(
                    f"{source}: expected a mapping with keys fx, fy, cx, cy, width, height; "
                    f"got {type(values).__name__}") from None
        unknown = set(values) - {"fx", "fy", "cx", "cy", "width", "height"}
        if unknown:
            raise VSLightningError(
                f"{source}: unknown intrinsics keys {sorted(unknown)}; "
                "expected only fx, fy, cx, cy, width, height")
        merged = asdict(base)
        try:
            for key, value in values.items():
                merged[key] = float(value) if key in ("fx", "fy", "cx", "cy") else int(value)
        except (TypeError, ValueError):
            raise VSLightningError(
                f"{source}: intrinsics values must be numbers; got {dict(values)}") from None
        out = cls(**merged)
        if not (out.fx > 0 and out.fy > 0 and out.width > 0 and out.height > 0
                and all(math.isfinite(v) for v in (out.fx, out.fy, out.cx, out.cy))):
            raise VSLightningError(
                f"{source}: expected finite fx, fy > 0 and width, height > 0; got {out}")
        return out

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the usual name
        """3x3 camera matrix (float64) at the native size."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, image_size: Sequence[int] | None) -> "Intrinsics":
        """Intrinsics of the image resized to ``image_size = (H, W)``.

        Uses the pixel-centre convention of ``cv2.resize``: ``x' = (x + 0.5) * s - 0.5``.
        """
        if image_size is None:
            return self
        h, w = int(image_size[0]), int(image_size[1])
        sx, sy = w / self.width, h / self.height
        return Intrinsics(fx=self.fx * sx, fy=self.fy * sy,
                          cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5,
                          width=w, height=h)


DEFAULT_INTRINSICS = Intrinsics()


def load_intrinsics(scene_dir: str | os.PathLike, default: Intrinsics | Mapping | None = None
                    ) -> Intrinsics:
    """``scene_dir/intrinsics.json`` if present (keys fx, fy, cx, cy, width, height), else ``default``."""
    base = default if isinstance(default, Intrinsics) else Intrinsics.from_mapping(default)
    path = Path(scene_dir) / "intrinsics.json"
    if not path.is_file():
        return base
    try:
        values = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise VSLightningError(f"{path}: could not parse intrinsics JSON ({exc}); "
                               "expected an object with fx, fy, cx, cy, width, height") from None
    if not isinstance(values, dict):
        raise VSLightningError(f"{path}: expected a JSON object with fx, fy, cx, cy, width, height")
    values = {k: v for k, v in values.items() if k in ("fx", "fy", "cx", "cy", "width", "height")}
    missing = {"fx", "fy", "cx", "cy"} - set(values)
    if missing:
        raise VSLightningError(f"{path}: missing intrinsics keys {sorted(missing)}; "
                               "expected fx, fy, cx, cy, width, height")
    return Intrinsics.from_mapping(values, base=base, source=str(path))


# --------------------------------------------------------------------------- images


def normalize_image(image01: np.ndarray, mean: Sequence[float] = FLOWNET_MEAN_RGB) -> torch.Tensor:
    """H×W×3 float image in [0, 1] → 3×H×W float32 tensor with the per-channel mean subtracted.

    Done in numpy on purpose: no torch intra-op threads per item (they oversubscribe the CPU
    when a loader runs in the main process).
    """
    return torch.from_numpy(normalize_array(image01, mean))


def denormalize_image(image: torch.Tensor, mean: Sequence[float] = FLOWNET_MEAN_RGB) -> np.ndarray:
    """Inverse of :func:`preprocess_image` (up to resizing): 3×H×W tensor → H×W×3 uint8 RGB."""
    arr = image.detach().cpu().numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
    arr = arr.astype(np.float32) + np.asarray(mean, dtype=np.float32).reshape(3, 1, 1)
    return np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8).transpose(1, 2, 0).copy()


def preprocess_image(rgb_uint8: np.ndarray, image_size: Sequence[int] | None,
                     mean: Sequence[float] = FLOWNET_MEAN_RGB) -> torch.Tensor:
    """The network's input preprocessing (:func:`vs_lightning.models.preprocess.preprocess_array`)
    as a 3×H×W float32 tensor: resize with ``cv2.INTER_AREA``, /255, minus FlowNet's mean."""
    return torch.from_numpy(preprocess_array(rgb_uint8, image_size, mean))


def read_color(path: str | os.PathLike) -> np.ndarray:
    """Read a colour image as H×W×3 uint8 **RGB** (cv2 reads BGR; converted here)."""
    p = Path(path)
    if not p.is_file():
        raise VSLightningError(f"{p}: colour image not found; expected an 8-bit RGB PNG")
    bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3 or bgr.shape[0] == 0 or bgr.shape[1] == 0:
        raise VSLightningError(f"{p}: could not decode colour image (unreadable or corrupt); "
                               "expected an 8-bit RGB PNG")
    if bgr.dtype != np.uint8:  # defensive: IMREAD_COLOR converts to 8 bit
        bgr = (bgr / 257).astype(np.uint8) if bgr.dtype == np.uint16 else bgr.astype(np.uint8)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_depth_raw(path: str | os.PathLike) -> np.ndarray:
    """Raw 7-Scenes depth: H×W uint16 millimetres, 65535 (and 0) = invalid."""
    p = Path(path)
    if not p.is_file():
        raise VSLightningError(f"{p}: depth image not found; expected a uint16 PNG in millimetres")
    depth = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise VSLightningError(f"{p}: could not decode depth image (unreadable or corrupt); "
                               "expected a uint16 PNG in millimetres")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise VSLightningError(f"{p}: depth has dtype {depth.dtype} and shape {depth.shape}; "
                               "expected a single-channel uint16 PNG in millimetres")
    return depth


def read_depth(path: str | os.PathLike) -> np.ndarray:
    """Depth in float32 **metres**; invalid pixels (raw 65535 or 0) are **0**."""
    raw = read_depth_raw(path)
    depth = raw.astype(np.float32) / np.float32(DEPTH_SCALE_MM_PER_M)
    depth[raw == DEPTH_INVALID_RAW] = 0.0
    return depth


# --------------------------------------------------------------------------- poses


def validate_pose(T: np.ndarray, source: str = "pose", tol: float = ROTATION_TOLERANCE) -> np.ndarray:
    """Check a 4×4 rigid transform; raise :class:`VSLightningError` naming ``source`` otherwise."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise VSLightningError(f"{source}: pose has shape {T.shape}; expected a 4x4 matrix")
    if not np.all(np.isfinite(T)):
        raise VSLightningError(f"{source}: pose contains NaN or inf; expected finite numbers")
    if np.max(np.abs(T[3] - (0.0, 0.0, 0.0, 1.0))) >= tol:
        raise VSLightningError(f"{source}: last row is {T[3].tolist()}; expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err >= tol:
        raise VSLightningError(
            f"{source}: rotation is not orthonormal (max|R^T R - I| = {err:.3g}); "
            f"expected < {tol:g}")
    det = float(np.linalg.det(R))
    if det <= 0:
        raise VSLightningError(f"{source}: rotation has det {det:.3g}; expected a proper "
                               "rotation (det > 0), not a reflection")
    return T


def _pose_is_valid(T: np.ndarray, tol: float = ROTATION_TOLERANCE) -> np.ndarray:
    """Vectorised form of :func:`validate_pose` for (..., 4, 4): a boolean per pose."""
    finite = np.all(np.isfinite(T), axis=(-2, -1))
    T = np.where(finite[..., None, None], T, 0.0)
    bottom = np.max(np.abs(T[..., 3, :] - (0.0, 0.0, 0.0, 1.0)), axis=-1) < tol
    R = T[..., :3, :3]
    ortho = np.max(np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)), axis=(-2, -1)) < tol
    return finite & bottom & ortho & (np.linalg.det(R) > 0)


def _parse_pose_matrix(text: str, source: str) -> np.ndarray:
    rows = [line.split() for line in text.splitlines() if line.strip()]
    if len(rows) != 4 or any(len(r) != 4 for r in rows):
        shape = f"{len(rows)} rows with {[len(r) for r in rows]} values"
        raise VSLightningError(f"{source}: pose file has {shape}; expected a 4x4 matrix "
                               "(4 lines of 4 whitespace-separated numbers)")
    try:
        T = np.array(rows, dtype=np.float64)
    except ValueError:
        raise VSLightningError(f"{source}: pose file holds non-numeric values; expected a 4x4 "
                               "matrix of numbers") from None
    return T


def parse_pose_text(text: str, source: str = "pose") -> np.ndarray:
    """Parse a 7-Scenes pose file's text (4 lines × 4 numbers, any whitespace) → float64 4×4."""
    return validate_pose(_parse_pose_matrix(text, source), source)


def _read_pose_unchecked(path: str) -> np.ndarray:
    try:
        with open(path) as fh:  # plain strings: pathlib dominated the build time of big sets
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise VSLightningError(f"{path}: could not read pose file ({exc.__class__.__name__}); "
                               "expected a text file with a 4x4 matrix") from None
    return _parse_pose_matrix(text, str(path))


def read_pose(path: str | os.PathLike) -> np.ndarray:
    """Read and validate a ``frame-XXXXXX.pose.txt`` (camera-to-world ``T_w_c``) → float64 4×4."""
    p = os.fspath(path)
    return validate_pose(_read_pose_unchecked(p), p)


def read_poses(paths: Sequence[str | os.PathLike]) -> np.ndarray:
    """Read and validate many pose files → (n, 4, 4) float64 (validation vectorised)."""
    ps = [os.fspath(p) for p in paths]
    if not ps:
        return np.zeros((0, 4, 4))
    poses = np.stack([_read_pose_unchecked(p) for p in ps])
    ok = _pose_is_valid(poses)
    if not np.all(ok):
        k = int(np.argmin(ok))
        validate_pose(poses[k], ps[k])  # raises with the precise reason
        raise VSLightningError(f"{ps[k]}: invalid pose")  # pragma: no cover - defensive
    return poses


# --------------------------------------------------------------------------- layout


def sequence_dir_name(sequence: int) -> str:
    """7-Scenes sequence folder name: 1 → ``seq-01``."""
    return f"seq-{int(sequence):02d}"


def frame_path(seq_dir: str | os.PathLike, frame: int, kind: str) -> Path:
    """Path of frame ``frame`` of kind ``color`` (png), ``depth`` (png) or ``pose`` (txt)."""
    ext = {"color": "color.png", "depth": "depth.png", "pose": "pose.txt"}.get(kind)
    if ext is None:
        raise VSLightningError(f"kind={kind!r}: expected 'color', 'depth' or 'pose'")
    return Path(seq_dir) / f"frame-{int(frame):06d}.{ext}"


def parse_split_text(text: str, source: str = "split") -> list[int]:
    """Parse a split file's text: ``sequenceN`` lines; ``#`` comments and blank lines skipped.

    Returns the sequence numbers in file order, duplicates removed.
    """
    out: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = _SPLIT_LINE_RE.match(line)
        if m is None:
            raise VSLightningError(f"{source}:{lineno}: unexpected line {raw!r}; expected "
                                   "'sequenceN' (e.g. 'sequence1'), a '#' comment or a blank line")
        n = int(m.group(1))
        if n not in out:
            out.append(n)
    return out


def read_split(path: str | os.PathLike) -> list[int]:
    """Read ``TrainSplit.txt`` / ``TestSplit.txt`` → sequence numbers (see :func:`parse_split_text`)."""
    p = Path(path)
    if not p.is_file():
        raise VSLightningError(f"{p}: split file not found; expected a text file with lines "
                               "'sequence1', 'sequence2', ...")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise VSLightningError(f"{p}: could not read split file ({exc.__class__.__name__})") from None
    return parse_split_text(text, str(p))


def _check_root(root: str | os.PathLike) -> Path:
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
    r = _check_root(root)
    return sorted(d.name for d in r.iterdir()
                  if d.is_dir() and not d.name.startswith(".") and _looks_like_scene(d))


def resolve_scenes(root: str | os.PathLike, scenes: str | Iterable[str]) -> list[str]:
    """Normalise a scene selection: ``"all"`` (every scene dir under ``root``), a name,
    a comma-separated string, or a list of names. Unknown names raise."""
    r = _check_root(root)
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


# --------------------------------------------------------------------------- writers


def write_pose(path: str | os.PathLike, T_w_c: np.ndarray) -> None:
    """Write a 4×4 pose in the 7-Scenes text format (tab separated, scientific notation)."""
    T = np.asarray(T_w_c, dtype=np.float64).reshape(4, 4)
    Path(path).write_text("".join("\t".join(f"{v:.9e}" for v in row) + "\t\n" for row in T))


def write_split(path: str | os.PathLike, sequences: Iterable[int]) -> None:
    """Write a split file (``sequenceN`` per line)."""
    Path(path).write_text("".join(f"sequence{int(n)}\n" for n in sequences))


def write_color(path: str | os.PathLike, rgb_uint8: np.ndarray) -> None:
    """Write an H×W×3 uint8 RGB image as PNG."""
    if not cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(rgb_uint8), cv2.COLOR_RGB2BGR)):
        raise VSLightningError(f"{path}: could not write colour PNG")


def write_depth(path: str | os.PathLike, depth_m: np.ndarray) -> None:
    """Write float metres as uint16 millimetres; non-finite or ≤ 0 → 65535 (invalid)."""
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    mm = np.full(d.shape, DEPTH_INVALID_RAW, dtype=np.uint16)
    mm[valid] = np.clip(np.round(d[valid] * DEPTH_SCALE_MM_PER_M), 1, DEPTH_INVALID_RAW - 1)
    if not cv2.imwrite(str(path), mm):
        raise VSLightningError(f"{path}: could not write depth PNG")


def write_intrinsics(scene_dir: str | os.PathLike, intrinsics: Intrinsics | Mapping) -> None:
    """Write ``scene_dir/intrinsics.json``."""
    intr = intrinsics if isinstance(intrinsics, Intrinsics) else Intrinsics.from_mapping(intrinsics)
    (Path(scene_dir) / "intrinsics.json").write_text(json.dumps(asdict(intr), indent=2) + "\n")


# --------------------------------------------------------------------------- pair dataset


def _pair_counts(n: int, max_gap: int) -> np.ndarray:
    """Number of partners of each frame position 0..n-1: min(p, G) + min(n-1-p, G)."""
    p = np.arange(n, dtype=np.int64)
    return np.minimum(p, max_gap) + np.minimum(n - 1 - p, max_gap)


def num_pairs(n: int, max_gap: int) -> int:
    """Ordered pairs with 1 ≤ |i − j| ≤ max_gap in a sequence of n frames: 2·Σ_{g=1..G}(n − g)."""
    return 2 * sum(max(n - g, 0) for g in range(1, max_gap + 1))


class SevenScenesPairs(Dataset):
    """Ordered frame pairs (i, j) of one sequence with ``1 ≤ |i − j| ≤ max_gap``.

    A sequence of n frames contributes ``2·Σ_{g=1..G}(n − g)`` pairs. Pairs are addressed by
    index arithmetic over cumulative per-frame partner counts (``np.searchsorted``), never a
    list of pairs; only pose files are read at construction (all poses are validated and
    cached, ~128 bytes a frame); images are read lazily in ``__getitem__``.

    Item (a dict):

    - ``current``, ``desired``: 3×H×W float32, :func:`preprocess_image` of frames i and j
      (colour jitter, if any, applied independently to each image in [0, 1] before the mean
      subtraction);
    - ``T_c_cs``: 4×4 float32, ``inv(T_w_c[i]) @ T_w_c[j]`` (desired seen from current);
    - ``pose``: 7 float32 ``[t, q wxyz]``, ``qw ≥ 0``;
    - ``K``: 3×3 float32 intrinsics scaled to ``image_size`` (for classical baselines);
    - ``scene`` (str), ``sequence``, ``current_frame``, ``desired_frame`` (frame numbers),
      ``index`` (ints);
    - with ``jitter_params`` (ColorJitter values, instead of ``color_jitter``): ``jitter`` (2×8
      float32: the current and desired image's draws, for
      :meth:`~vs_lightning.data.transforms.PairColorJitter.apply_batch` after transfer);
    ``frame_cache``: a folder where each frame is kept decoded and resized (``.npy``): the first
    epoch decodes the PNGs, later ones read the small arrays (a frame newer than its cached copy
    is decoded again).

    - with ``return_depth``: ``current_depth``, ``desired_depth`` (H×W float32 metres,
      invalid = 0, nearest-neighbour resized).

    ``zero_motion_fraction = f`` appends ``round(f / (1 − f) · n_motion)`` pairs (i, i) with
    identity label, so that they make up a fraction ``f`` of the data set (indices
    ``n_motion .. len − 1``, spread evenly over all frames).

    Keys: ``ds[index]`` uses the global torch RNG for colour jitter (seed it, or use worker
    seeding); ``ds[(index, epoch)]`` (what :class:`~vs_lightning.data.datamodule.PairSampler`
    yields) draws the jitter from a generator seeded by ``(seed, epoch, index)``, so the
    output is independent of worker count, rank and order.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        scenes: str | Sequence[str],
        split: str = "train",
        max_gap: int = 10,
        image_size: Sequence[int] | None = (384, 512),
        *,
        zero_motion_fraction: float = 0.0,
        color_jitter: Any = None,
        seed: int = 0,
        intrinsics: Intrinsics | Mapping[str, Any] | None = None,
        return_depth: bool = False,
        mean: Sequence[float] = FLOWNET_MEAN_RGB,
        jitter_params: Any = None,
        frame_cache: str | os.PathLike | None = None,
    ) -> None:
        super().__init__()
        self.root = _check_root(root)
        self.split = str(split)
        if self.split not in SPLIT_FILES:
            raise VSLightningError(f"split={split!r}: expected one of {sorted(SPLIT_FILES)}")
        try:
            self.max_gap = operator.index(max_gap)
        except TypeError:
            raise VSLightningError(f"max_gap={max_gap!r}: expected an int ≥ 1") from None
        if self.max_gap < 1:
            raise VSLightningError(f"max_gap={max_gap!r}: expected an int ≥ 1")
        self.image_size = _as_hw(image_size)
        zf = float(zero_motion_fraction)
        if not (0.0 <= zf < 1.0):
            raise VSLightningError(f"zero_motion_fraction={zero_motion_fraction!r}: expected 0 ≤ f < 1")
        self.zero_motion_fraction = zf
        self.seed = int(seed)
        self.return_depth = bool(return_depth)
        self.mean = tuple(float(m) for m in mean)
        if len(self.mean) != 3:
            raise VSLightningError(f"mean={mean!r}: expected 3 per-channel values")
        self.color_jitter = _make_jitter(color_jitter)
        # jitter drawn here but applied to the batch after transfer (PairDataModule's jitter_on=batch)
        self.jitter_params = _make_jitter(jitter_params) if color_jitter is None else None
        self.frame_cache = None if frame_cache in (None, "") else Path(frame_cache).expanduser()

        base_intr = intrinsics if isinstance(intrinsics, Intrinsics) else \
            Intrinsics.from_mapping(intrinsics, source="data.intrinsics")
        self.scenes = resolve_scenes(self.root, scenes)
        self.intrinsics: dict[str, Intrinsics] = {}
        self.sequences: list[SequenceInfo] = []
        for scene in self.scenes:
            scene_dir = self.root / scene
            self.intrinsics[scene] = load_intrinsics(scene_dir, base_intr)
            for n in split_sequences(scene_dir, self.split):
                self.sequences.append(load_sequence(scene_dir, n, scene=scene))

        if self.return_depth:  # refuse wrong depth formats now, not when a batch first reaches them
            self._probe_depth()
        lengths = np.array([len(s) for s in self.sequences], dtype=np.int64)
        self._seq_offsets = np.concatenate([[0], np.cumsum(lengths)])  # global frame → sequence
        self._poses = np.concatenate([s.poses for s in self.sequences])  # (F, 4, 4) float64
        self._frames = np.concatenate([s.frames for s in self.sequences])
        counts = np.concatenate([_pair_counts(len(s), self.max_gap) for s in self.sequences])
        self._pair_offsets = np.concatenate([[0], np.cumsum(counts)])  # global frame → first pair
        self.num_frames = int(self._seq_offsets[-1])
        self.num_motion_pairs = int(self._pair_offsets[-1])
        self.num_zero_motion_pairs = int(round(zf / (1.0 - zf) * self.num_motion_pairs)) if zf else 0
        if len(self) == 0:
            raise VSLightningError(
                f"{self.root}: scenes {self.scenes} split {self.split!r} give no pairs with "
                f"max_gap={self.max_gap}; expected sequences with at least 2 frames")

    def _probe_depth(self) -> None:
        """Decode each sequence's first depth frame and check its type and scale
        (:func:`vs_lightning.data.check.check_depth_image`); ``python -m vs_lightning.data.check``
        checks every frame."""
        from vs_lightning.data.check import check_depth_image

        for seq in self.sequences:
            path = frame_path(seq.path, int(seq.frames[0]), "depth")
            if not path.is_file():
                raise VSLightningError(f"{path}: depth image not found, but data.return_depth=true needs depth "
                                       "for every frame (uint16 PNG, millimetres)")
            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if raw is None:
                raise VSLightningError(f"{path}: could not decode depth image (unreadable or corrupt)")
            why = check_depth_image(raw)
            if why:
                raise VSLightningError(f"{path}: {why}")

    # ----------------------------------------------------------------- indexing

    def __len__(self) -> int:
        return self.num_motion_pairs + self.num_zero_motion_pairs

    def pair_frames(self, index: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global frame indices (current, desired) of pair ``index`` (scalar or array)."""
        idx = np.asarray(index, dtype=np.int64)
        n = len(self)
        if np.any((idx < -n) | (idx >= n)):
            raise IndexError(f"pair index {index} out of range for {n} pairs")
        idx = np.where(idx < 0, idx + n, idx)
        motion = idx < self.num_motion_pairs
        m_idx = np.where(motion, idx, 0)
        g = np.searchsorted(self._pair_offsets, m_idx, side="right") - 1
        k = m_idx - self._pair_offsets[g]
        seq = np.searchsorted(self._seq_offsets, g, side="right") - 1
        pos = g - self._seq_offsets[seq]
        back = np.minimum(pos, self.max_gap)
        j = np.where(k < back, g - back + k, g + 1 + (k - back))
        if self.num_zero_motion_pairs:
            z = np.where(motion, 0, idx - self.num_motion_pairs)
            zg = (z * self.num_frames) // self.num_zero_motion_pairs
            g = np.where(motion, g, zg)
            j = np.where(motion, j, zg)
        return g, j

    def frame_info(self, global_frame: int) -> tuple[SequenceInfo, int]:
        """(sequence, frame number) of a global frame index."""
        s = int(np.searchsorted(self._seq_offsets, global_frame, side="right") - 1)
        return self.sequences[s], int(self._frames[global_frame])

    def label(self, index: int) -> np.ndarray:
        """``T_c_cs`` (float64 4×4) of pair ``index``."""
        from vs_lightning.geometry import relative_pose

        g, j = (int(v) for v in self.pair_frames(index))
        if g == j:
            return np.eye(4)
        return np.asarray(relative_pose(self._poses[g], self._poses[j]), dtype=np.float64)

    def camera_matrix(self, scene: str, image_size: Sequence[int] | None = None) -> np.ndarray:
        """3×3 intrinsics of ``scene`` for images of ``image_size`` (default: the dataset's size)."""
        size = self.image_size if image_size is None else image_size
        return self.intrinsics[scene].scaled(size).K

    # ----------------------------------------------------------------- items

    def _generator(self, index: int, epoch: int | None) -> torch.Generator | None:
        if epoch is None:
            return None
        state = np.random.SeedSequence([self.seed, int(epoch), int(index)]).generate_state(2)
        return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))

    def _decoded(self, seq: SequenceInfo, frame: int, kind: str, cache: dict | None) -> np.ndarray:
        """A frame's colour (uint8, resized) or depth (metres, resized) image; ``cache`` (one
        per batch, see :meth:`__getitems__`) decodes a frame shared by several pairs once."""
        key = (id(seq), frame, kind)
        if cache is not None and key in cache:
            return cache[key]
        src = frame_path(seq.path, frame, kind)
        stored = self._cached_path(seq, frame, kind)
        out = None
        if stored is not None and stored.is_file():
            try:
                if stored.stat().st_mtime_ns >= src.stat().st_mtime_ns:  # older than its PNG: stale
                    out = np.load(stored)
            except (OSError, ValueError):  # a half-written or foreign file: decode again
                out = None
        if out is None:
            if kind == "color":
                out = resize_image(read_color(src), self.image_size)
            else:
                out = read_depth(src)
                if self.image_size is not None and out.shape != self.image_size:
                    out = cv2.resize(out, (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_NEAREST)
            if stored is not None:
                stored.parent.mkdir(parents=True, exist_ok=True)
                tmp = stored.with_name(f"{stored.stem}.{os.getpid()}.tmp.npy")
                np.save(tmp, out)
                os.replace(tmp, stored)  # atomic: readers never see a partial file
        if cache is not None:
            cache[key] = out
        return out

    def _cached_path(self, seq: SequenceInfo, frame: int, kind: str) -> Path | None:
        """Where ``frame_cache`` keeps a frame decoded and resized to ``image_size``."""
        if self.frame_cache is None:
            return None
        size = "native" if self.image_size is None else f"{self.image_size[1]}x{self.image_size[0]}"
        rel = Path(seq.path).resolve().relative_to(self.root.resolve())
        return self.frame_cache / size / rel / f"frame-{frame:06d}.{kind}.npy"

    def _image(self, seq: SequenceInfo, frame: int, gen: torch.Generator | None, cache: dict | None = None
               ) -> torch.Tensor:
        rgb = self._decoded(seq, frame, "color", cache)
        if self.color_jitter is None:
            return preprocess_image(rgb, None, self.mean)
        return normalize_image(self.color_jitter(image_to_float(rgb), generator=gen), self.mean)

    def _depth(self, seq: SequenceInfo, frame: int, cache: dict | None = None) -> torch.Tensor:
        return torch.from_numpy(self._decoded(seq, frame, "depth", cache))

    def __getitems__(self, keys: list) -> list[dict[str, Any]]:
        """A batch of items (what the DataLoader asks for): each frame is decoded once even when
        several pairs of the batch share it."""
        cache: dict = {}
        return [self._item(key, cache) for key in keys]

    def __getitem__(self, key: int | tuple[int, int]) -> dict[str, Any]:
        return self._item(key, None)

    def _item(self, key: int | tuple[int, int], cache: dict | None) -> dict[str, Any]:
        if isinstance(key, tuple):
            index, epoch = operator.index(key[0]), operator.index(key[1])
        else:
            index, epoch = operator.index(key), None
        if index < 0:
            index += len(self)
        g, j = (int(v) for v in self.pair_frames(index))
        seq_c, frame_c = self.frame_info(g)
        seq_d, frame_d = self.frame_info(j)
        jittered = self.color_jitter is not None or self.jitter_params is not None
        gen = self._generator(index, epoch) if jittered else None
        T = self.label(index)
        from vs_lightning.geometry import matrix_to_pose

        pose = np.asarray(matrix_to_pose(T), dtype=np.float64)
        item: dict[str, Any] = {
            "current": self._image(seq_c, frame_c, gen, cache),
            "desired": self._image(seq_d, frame_d, gen, cache),
            "T_c_cs": torch.from_numpy(T.astype(np.float32)),
            "pose": torch.from_numpy(pose.astype(np.float32)),
            "K": torch.from_numpy(self.camera_matrix(seq_c.scene).astype(np.float32)),
            "scene": seq_c.scene,
            "sequence": seq_c.sequence,
            "current_frame": frame_c,
            "desired_frame": frame_d,
            "index": index,
        }
        if self.jitter_params is not None:  # (2, 8): current's then desired's draws, as _image makes them
            item["jitter"] = torch.stack([self.jitter_params.sample_params(gen), self.jitter_params.sample_params(gen)])
        if self.return_depth:
            item["current_depth"] = self._depth(seq_c, frame_c, cache)
            item["desired_depth"] = self._depth(seq_d, frame_d, cache)
        return item

    def __repr__(self) -> str:
        return (f"SevenScenesPairs(root={str(self.root)!r}, scenes={self.scenes}, split={self.split!r}, "
                f"max_gap={self.max_gap}, image_size={self.image_size}, sequences={len(self.sequences)}, "
                f"frames={self.num_frames}, pairs={len(self)})")


def _make_jitter(spec: Any):
    """None / mapping of ColorJitter args / a callable ``f(img, generator=None) -> img``
    (H×W×3 float32 numpy in [0, 1], like :class:`PairColorJitter`) → callable or None."""
    if spec is None:
        return None
    from vs_lightning.data.transforms import PairColorJitter

    if isinstance(spec, PairColorJitter):
        return spec if spec.enabled else None
    if callable(spec):
        return spec
    jitter = PairColorJitter.from_config(spec)
    return jitter if jitter.enabled else None
