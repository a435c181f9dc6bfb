"""Reading, validating and writing the files of a 7-Scenes-format tree: colour and depth images,
poses, split files, intrinsics. (Where they lie: :mod:`vs_lightning.data.layout`.)

Depth: :func:`read_depth` returns float32 metres with **invalid pixels = 0**
(both the raw 65535 marker and raw 0); :func:`read_depth_raw` keeps the uint16 values
(7-Scenes: uint16 millimetres, 65535 = invalid).

Pose validation (done for every frame when a dataset is built, so errors surface
early): a ``frame-XXXXXX.pose.txt`` holds the 4×4 camera-to-world ``T_w_c``; the file must
hold 4 rows of 4 finite numbers, the last row must be ``[0, 0, 0, 1]`` (within
``ROTATION_TOLERANCE``) and the rotation block ``R`` must satisfy
``max|R^T R - I| < ROTATION_TOLERANCE`` (1e-3) and ``det R > 0``.

Split files (``TrainSplit.txt`` / ``TestSplit.txt``): lines ``sequenceN``; ``#`` comments and
blank lines are skipped. ``intrinsics.json`` (optional, one per scene): ``{"fx", "fy", "cx",
"cy", "width", "height"}``, read into a :class:`~vs_lightning.camera.PinholeCamera`.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import cv2
import numpy as np

from vs_lightning.camera import INTRINSICS_KEYS, PinholeCamera
from vs_lightning.errors import VSLightningError

__all__ = [
    "DEPTH_INVALID_RAW",
    "DEPTH_SCALE_MM_PER_M",
    "ROTATION_TOLERANCE",
    "PNG_DECODERS",
    "PNG_DECODER_ENV",
    "png_decoder",
    "image_size_of",
    "png_signature_problem",
    "check_png_signatures",
    "read_color",
    "read_depth",
    "read_depth_raw",
    "read_pose",
    "read_poses",
    "parse_pose_text",
    "validate_pose",
    "read_split",
    "parse_split_text",
    "load_intrinsics",
    "write_pose",
    "write_split",
    "write_color",
    "write_depth",
    "write_intrinsics",
]

DEPTH_INVALID_RAW = 65535
DEPTH_SCALE_MM_PER_M = 1000.0
ROTATION_TOLERANCE = 1e-3
_SPLIT_LINE_RE = re.compile(r"^sequence\s*(\d+)$", re.IGNORECASE)


# --------------------------------------------------------------------------- images


#: PNG decoders of :func:`read_color` / :func:`read_depth_raw`, in order of preference: libspng
#: (``pyspng``, ≈ 20–25 % faster than OpenCV on 7-Scenes frames, bit-identical;
#: ``benchmarks/bench_decode.py``) when it is installed, else OpenCV, which is always there.
PNG_DECODERS = ("pyspng", "cv2")
#: environment variable that forces one of :data:`PNG_DECODERS` (read at each call, so it
#: reaches loader workers, forked or spawned): how the benchmarks time the old OpenCV path
PNG_DECODER_ENV = "VS_LIGHTNING_PNG_DECODER"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_spng = None  # the pyspng module once imported; False when it is not installed


def _pyspng():
    global _spng
    if _spng is None:
        try:
            import pyspng
            _spng = pyspng
        except ImportError:  # optional: OpenCV decodes the same pixels, a little slower
            _spng = False
    return _spng


def png_decoder() -> str:
    """The PNG decoder in use: ``$VS_LIGHTNING_PNG_DECODER`` if set, else ``pyspng`` if it is
    installed, else ``cv2``."""
    forced = os.environ.get(PNG_DECODER_ENV, "").strip().lower()
    if forced:
        if forced not in PNG_DECODERS:
            raise VSLightningError(f"{PNG_DECODER_ENV}={forced!r}: expected one of {list(PNG_DECODERS)}")
        if forced == "pyspng" and not _pyspng():
            raise VSLightningError(f"{PNG_DECODER_ENV}=pyspng but pyspng is not installed "
                                   "(pip install pyspng, or unset it to use OpenCV)")
        return forced
    return "pyspng" if _pyspng() else "cv2"


def _png_format(data: bytes) -> tuple[int, int] | None:
    """(bit depth, colour type) from a PNG's IHDR, or ``None`` if ``data`` is not a PNG."""
    if len(data) < 33 or not data.startswith(_PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    return data[24], data[25]


def _spng_decode(data: bytes, source: Path, what: str) -> np.ndarray:
    try:
        return _spng.load(data)
    except Exception as exc:  # libspng's error (RuntimeError, ...) names the PNG fault, not the file
        raise VSLightningError(f"{source}: could not decode {what} ({exc}); the PNG is corrupt or "
                               "truncated") from None


def _read_bytes(p: Path, what: str) -> bytes:
    try:
        with open(p, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise VSLightningError(f"{p}: could not read {what} ({exc.__class__.__name__}: {exc.strerror})") from None


def read_color(path: str | os.PathLike) -> np.ndarray:
    """Read a colour image as H×W×3 uint8 **RGB** (the pixels ``cv2.imread`` gives, in RGB order).

    8-bit RGB PNGs (7-Scenes', the renderer's) are decoded by libspng when ``pyspng`` is
    installed; every other file by OpenCV (grey, alpha, palette and 16-bit PNGs are converted
    the way ``cv2.IMREAD_COLOR`` converts them).
    """
    p = Path(path)
    if not p.is_file():
        raise VSLightningError(f"{p}: colour image not found; expected an 8-bit RGB PNG")
    if png_decoder() == "pyspng":
        data = _read_bytes(p, "colour image")
        if _png_format(data) == (8, 2):  # 8-bit truecolour: libspng's RGB8 output is cv2's, as RGB
            return _spng_decode(data, p, "colour image")
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
    else:
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3 or bgr.shape[0] == 0 or bgr.shape[1] == 0:
        raise VSLightningError(f"{p}: could not decode colour image (unreadable or corrupt); "
                               "expected an 8-bit RGB PNG")
    if bgr.dtype != np.uint8:  # defensive: IMREAD_COLOR converts to 8 bit
        bgr = (bgr / 257).astype(np.uint8) if bgr.dtype == np.uint16 else bgr.astype(np.uint8)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def png_signature_problem(path: str | os.PathLike) -> str | None:
    """Why the file at ``path`` is not a PNG, judged by its first 8 bytes (the PNG signature,
    ``89 50 4E 47 0D 0A 1A 0A``; no pixel is decoded), or ``None`` when it starts like one.

    A file that starts like a PNG may still be truncated or corrupt further on: that shows when
    it is decoded (``python -m vs_lightning.data.check``, ``data.validate=true``)."""
    try:  # os-level calls: a data set's every frame is read this way when it is opened
        fd = os.open(path, os.O_RDONLY)
        try:
            head = os.read(fd, len(_PNG_SIGNATURE))
        finally:
            os.close(fd)
    except OSError as exc:
        return f"could not read it ({exc.__class__.__name__}: {exc.strerror})"
    if head == _PNG_SIGNATURE:
        return None
    if not head:
        return "the file is empty, not a PNG"
    return f"not a PNG file (its first {len(head)} bytes are {head.hex(' ')}, not the PNG signature)"


def check_png_signatures(paths: Iterable[str | os.PathLike], what: str = "colour image",
                         expected: str = "an 8-bit RGB PNG") -> None:
    """Read the 8-byte signature of every file of ``paths`` (:func:`png_signature_problem`) and
    raise one :class:`VSLightningError` naming the first that is not a PNG (and how many others
    are not). What opening a data set costs: one small read per file, no decoding."""
    first, more = None, 0
    for path in paths:
        why = png_signature_problem(path)
        if why is None:
            continue
        if first is None:
            first = (path, why)
        else:
            more += 1
    if first is not None:
        others = f" ({more} more file(s) like it)" if more else ""
        raise VSLightningError(f"{first[0]}: {what}: {first[1]}{others}; expected {expected}")


def image_size_of(path: str | os.PathLike) -> tuple[int, int]:
    """(H, W) of an image file: from a PNG's header (33 bytes read), else by decoding it."""
    p = Path(path)
    with open(p, "rb") as fh:
        head = fh.read(33)
    if _png_format(head) is not None:
        return int.from_bytes(head[20:24], "big"), int.from_bytes(head[16:20], "big")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise VSLightningError(f"{p}: could not decode image (unreadable or corrupt)")
    return img.shape[0], img.shape[1]


def read_depth_raw(path: str | os.PathLike) -> np.ndarray:
    """Raw 7-Scenes depth: H×W uint16 millimetres, 65535 (and 0) = invalid."""
    p = Path(path)
    if not p.is_file():
        raise VSLightningError(f"{p}: depth image not found; expected a uint16 PNG in millimetres")
    depth = None
    if png_decoder() == "pyspng":
        data = _read_bytes(p, "depth image")
        if _png_format(data) == (16, 0):  # 16-bit grey: pyspng returns it as grey + alpha (GA16)
            depth = np.ascontiguousarray(_spng_decode(data, p, "depth image")[..., 0])
        elif data:
            depth = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    else:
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


# --------------------------------------------------------------------------- splits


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



# --------------------------------------------------------------------------- intrinsics


def load_intrinsics(scene_dir: str | os.PathLike, default: PinholeCamera | Mapping | None = None
                    ) -> PinholeCamera:
    """``scene_dir/intrinsics.json`` if present (keys fx, fy, cx, cy, width, height), else
    ``default`` (a camera, a mapping over :data:`~vs_lightning.camera.SEVEN_SCENES_CAMERA`, or
    ``None``: that camera)."""
    base = default if isinstance(default, PinholeCamera) else PinholeCamera.from_mapping(default)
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
    values = {k: v for k, v in values.items() if k in INTRINSICS_KEYS}
    missing = {"fx", "fy", "cx", "cy"} - set(values)
    if missing:
        raise VSLightningError(f"{path}: missing intrinsics keys {sorted(missing)}; "
                               "expected fx, fy, cx, cy, width, height")
    return PinholeCamera.from_mapping(values, base=base, source=str(path))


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




def write_intrinsics(scene_dir: str | os.PathLike, camera: PinholeCamera | Mapping) -> None:
    """Write ``scene_dir/intrinsics.json`` (fx, fy, cx, cy, width, height of ``camera``)."""
    camera = camera if isinstance(camera, PinholeCamera) else PinholeCamera.from_mapping(camera)
    (Path(scene_dir) / "intrinsics.json").write_text(json.dumps(camera.to_mapping(), indent=2) + "\n")
