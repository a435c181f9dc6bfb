"""The pair dataset :class:`SevenScenesPairs` over a 7-Scenes-format tree, and the item tensors.

Conventions (see ``vs_lightning.geometry``): the label of a pair (current frame i,
desired frame j) is ``T_c_cs = inv(T_w_c[i]) @ T_w_c[j]``; the pose vector is
``[tx, ty, tz, qw, qx, qy, qz]`` with ``qw >= 0``, translation in metres. Files and layout:
:mod:`vs_lightning.data.files`, :mod:`vs_lightning.data.layout`.
"""

from __future__ import annotations

import io
import logging
import operator
import os
import zlib
from pathlib import Path
from typing import Any, Mapping, Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from vs_lightning.camera import PinholeCamera
from vs_lightning.data.files import (DEPTH_INVALID_RAW, DEPTH_SCALE_MM_PER_M, check_png_signatures, image_size_of,
                                     load_intrinsics, read_color, read_depth_raw)
from vs_lightning.data.layout import (SPLIT_FILES, SequenceInfo, checked_root, frame_path, load_sequence,
                                      resolve_scenes, split_sequences)
from vs_lightning.errors import VSLightningError
from vs_lightning.preprocess import FLOWNET_MEAN_RGB, image_to_float, normalize_array, preprocess_array, resize_image
from vs_lightning.preprocess import as_hw as _as_hw

__all__ = [
    "FLOWNET_MEAN_RGB",
    "SevenScenesPairs",
    "num_pairs",
    "preprocess_image",
    "normalize_image",
    "denormalize_image",
]

# the network's input contract lives in vs_lightning.preprocess (FLOWNET_MEAN_RGB re-exported here)

log = logging.getLogger(__name__)

#: ``data.frame_cache`` entry format: the ``.npy`` (numpy's header + the array) followed by a
#: trailer of :data:`_CACHE_MAGIC` + the CRC-32 of everything before it (little-endian uint32).
#: A digest rather than a size/shape/dtype + header check: a crash between the write and the
#: disk's flush, a partial copy or bit rot can leave a file of the right size and a valid
#: header whose pixels are zeros or garbage; only a digest of the payload tells. CRC-32 costs
#: ≈ 0.2 ms per 512×384 entry (3.5 GB/s here), a few % of a warm pair. (``v2``: entries of the
#: format before, without a digest, are not read.)
_CACHE_VERSION = "v2"
_CACHE_MAGIC = b"VSLFCRC1"
_CACHE_TRAILER = len(_CACHE_MAGIC) + 4
_NPY_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


# --------------------------------------------------------------------------- item tensors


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
    """The network's input preprocessing (:func:`vs_lightning.preprocess.preprocess_array`)
    as a 3×H×W float32 tensor: resize with ``cv2.INTER_AREA``, /255, minus FlowNet's mean."""
    return torch.from_numpy(preprocess_array(rgb_uint8, image_size, mean))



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
    ``frame_cache``: a folder where each frame is kept decoded and resized (``.npy`` + a CRC-32
    digest): the first epoch decodes the PNGs, later ones read the small arrays (a frame newer
    than its cached copy, or whose copy is damaged — digest, header, shape or dtype wrong — is
    decoded again and its entry rewritten atomically).

    - with ``return_depth``: ``current_depth``, ``desired_depth`` (H×W float32 metres,
      invalid = 0, nearest-neighbour resized); each depth PNG must be single-channel uint16 of
      its sequence's size (checked as it is decoded: an error names the file).

    Every colour file's 8-byte PNG signature is read when the data set is built: a file that is
    not a PNG at all is refused then, naming it. A colour or depth PNG that cannot be decoded
    raises :class:`VSLightningError` naming the file: the run stops (checkpoints already written
    stay as they are) rather than skipping the pair, since a data set that silently shrinks hides
    a broken copy or disk.

    ``zero_motion_fraction = f`` appends ``round(f / (1 − f) · n_motion)`` pairs (i, i) with
    identity label, so that they make up a fraction ``f`` of the data set (indices
    ``n_motion .. len − 1``, spread evenly over all frames).

    ``shading_fraction``: that fraction of the images (each image of a pair drawn on its own) gets
    random light pools and shadows (:class:`~vs_lightning.data.shading.RandomShading`, after the
    colour jitter, in the loader), the labels unchanged.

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
        shading_fraction: float = 0.0,
        color_jitter: Any = None,
        seed: int = 0,
        intrinsics: PinholeCamera | Mapping[str, Any] | None = None,
        return_depth: bool = False,
        mean: Sequence[float] = FLOWNET_MEAN_RGB,
        jitter_params: Any = None,
        frame_cache: str | os.PathLike | None = None,
    ) -> None:
        super().__init__()
        self.root = checked_root(root)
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
        from vs_lightning.data.shading import RandomShading

        shading = RandomShading(shading_fraction)  # checks the fraction
        self.shading = shading if shading.enabled else None

        base_intr = intrinsics if isinstance(intrinsics, PinholeCamera) else \
            PinholeCamera.from_mapping(intrinsics, source="data.intrinsics")
        self.scenes = resolve_scenes(self.root, scenes)
        self.intrinsics: dict[str, PinholeCamera] = {}  # the native camera of each scene
        self.sequences: list[SequenceInfo] = []
        for scene in self.scenes:
            scene_dir = self.root / scene
            self.intrinsics[scene] = load_intrinsics(scene_dir, base_intr)
            for n in split_sequences(scene_dir, self.split):
                self.sequences.append(load_sequence(scene_dir, n, scene=scene))

        # a colour file that is not a PNG at all (a wrong signature: another format, random bytes, an
        # error page saved under the name) is refused now, not when a batch first reaches it: 8 bytes
        # read per frame, nothing decoded (a PNG damaged further on shows when it is decoded)
        check_png_signatures(os.path.join(s.path, f"frame-{f:06d}.color.png") for s in self.sequences for f in s.frames)
        self._depth_hw: dict[str, tuple[int, int]] = {}  # sequence path → (H, W) of its depth frames
        self._cache_dirs: dict[str, Path] = {}  # sequence path → its data.frame_cache folder
        if self.return_depth:  # refuse wrong depth formats now, not when a batch first reaches them
            self._probe_depth()
        m = np.asarray(self.mean, dtype=np.float32)
        # (image / 255 − mean) of every uint8 value, per channel, in float32 with the very
        # operations of preprocess_array: cv2.LUT then gives its output bit for bit, 4x faster
        self._lut = [np.arange(256, dtype=np.float32) * np.float32(1.0 / 255.0) - m[c] for c in range(3)]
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
        (:func:`vs_lightning.data.check.check_depth_image`) against the size of the sequence's
        first colour frame, which every later depth frame must have (checked as each is decoded,
        :meth:`_check_depth`); ``python -m vs_lightning.data.check`` checks every frame."""
        from vs_lightning.data.check import check_depth_image

        for seq in self.sequences:
            path = frame_path(seq.path, int(seq.frames[0]), "depth")
            if not path.is_file():
                raise VSLightningError(f"{path}: depth image not found, but data.return_depth=true needs depth "
                                       "for every frame (uint16 PNG, millimetres)")
            raw = read_depth_raw(path)  # raises naming the file: unreadable, not single-channel uint16
            colour = frame_path(seq.path, int(seq.frames[0]), "color")
            hw = image_size_of(colour) if colour.is_file() else None
            why = check_depth_image(raw, hw)
            if why:
                raise VSLightningError(f"{path}: {why}")
            self._depth_hw[str(seq.path)] = raw.shape

    def _check_depth(self, seq: SequenceInfo, path: Path, raw: np.ndarray) -> None:
        """Per decoded depth frame, cheap (no pass over the pixels): single-channel uint16
        (:func:`read_depth_raw` refuses anything else) of the sequence's depth size."""
        hw = self._depth_hw.get(str(seq.path))
        if hw is not None and raw.shape != hw:
            raise VSLightningError(
                f"{path}: depth is {raw.shape[1]}×{raw.shape[0]} but this sequence's depth frames are "
                f"{hw[1]}×{hw[0]} (its first frame's colour and depth size); every depth frame must match it")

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
        camera = self.intrinsics[scene]
        if size is not None:
            camera = camera.resize(size[1], size[0])
        return camera.K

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
        if stored is not None:
            out = self._load_cached(stored, src, kind)
        if out is None:
            if kind == "color":
                out = resize_image(read_color(src), self.image_size)
            else:
                raw = read_depth_raw(src)
                self._check_depth(seq, src, raw)
                # nearest-neighbour picks pixels: resizing the raw millimetres first and converting
                # only the pixels kept gives the same metres as converting first (16x fewer at 128×96)
                if self.image_size is not None and raw.shape != self.image_size:
                    raw = cv2.resize(raw, (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_NEAREST)
                out = raw.astype(np.float32) / np.float32(DEPTH_SCALE_MM_PER_M)
                out[raw == DEPTH_INVALID_RAW] = 0.0
            if stored is not None:
                self._store_cached(stored, out)
        if cache is not None:
            cache[key] = out
        return out

    def _expected(self, kind: str) -> tuple[tuple[int, ...] | None, np.dtype]:
        """Shape (``None``: any, native size) and dtype of a decoded frame of ``kind``."""
        hw = self.image_size
        if kind == "color":
            return (None if hw is None else (*hw, 3)), np.dtype(np.uint8)
        return (None if hw is None else tuple(hw)), np.dtype(np.float32)

    def _load_cached(self, stored: Path, src: Path, kind: str) -> np.ndarray | None:
        """The cached frame, or ``None`` when there is none, it is older than its PNG (stale)
        or it is damaged (digest, header, shape or dtype wrong: logged, decoded again)."""
        try:
            st = stored.stat()
            if st.st_mtime_ns < src.stat().st_mtime_ns:  # the PNG changed after caching: stale
                return None
            buf = bytearray(st.st_size)  # writable: torch.from_numpy shares it without a copy
            with open(stored, "rb", buffering=0) as fh:
                n = fh.readinto(buf)
        except OSError:  # not cached yet (or unreadable: decode again)
            return None
        why = None
        if n != len(buf) or n < _CACHE_TRAILER or bytes(buf[-_CACHE_TRAILER:-4]) != _CACHE_MAGIC:
            why = "truncated or not a frame-cache file"
        elif zlib.crc32(memoryview(buf)[:-_CACHE_TRAILER]) != int.from_bytes(buf[-4:], "little"):
            why = "digest mismatch"
        else:
            try:
                head = io.BytesIO(memoryview(buf)[:min(n, 4096)])
                version = np.lib.format.read_magic(head)
                read_header = _NPY_HEADER_READERS.get(version)
                if read_header is None:
                    raise ValueError(f"npy format {version}")
                shape, fortran, dtype = read_header(head)
                want_shape, want_dtype = self._expected(kind)
                count = int(np.prod(shape))
                if fortran or dtype != want_dtype or (want_shape is not None and tuple(shape) != want_shape) \
                        or head.tell() + count * dtype.itemsize != n - _CACHE_TRAILER:
                    why = f"holds {dtype} {tuple(shape)}; expected {want_dtype} {want_shape or '(native size)'}"
                else:
                    return np.frombuffer(buf, dtype, count, offset=head.tell()).reshape(shape)
            except (ValueError, SyntaxError, TypeError) as exc:  # a damaged .npy header
                why = f"bad header ({exc.__class__.__name__})"
        log.warning("%s: damaged data.frame_cache entry (%s); decoding %s again and rewriting it", stored, why, src)
        return None

    @staticmethod
    def _store_cached(stored: Path, out: np.ndarray) -> None:
        """Write a cache entry (``.npy`` + digest trailer) atomically: a temporary file renamed
        over the entry, so a reader sees the old entry, no entry or the whole new one."""
        stored.parent.mkdir(parents=True, exist_ok=True)
        bio = io.BytesIO()
        np.save(bio, np.ascontiguousarray(out))
        body = bio.getbuffer()
        tmp = stored.with_name(f"{stored.stem}.{os.getpid()}.tmp.npy")
        with open(tmp, "wb") as fh:
            fh.write(body)
            fh.write(_CACHE_MAGIC + zlib.crc32(body).to_bytes(4, "little"))
        os.replace(tmp, stored)

    def _cached_path(self, seq: SequenceInfo, frame: int, kind: str) -> Path | None:
        """Where ``frame_cache`` keeps a frame decoded and resized to ``image_size``."""
        if self.frame_cache is None:
            return None
        folder = self._cache_dirs.get(str(seq.path))
        if folder is None:  # once per sequence: resolve() costs a few syscalls, ≈ 0.1 ms a frame
            size = "native" if self.image_size is None else f"{self.image_size[1]}x{self.image_size[0]}"
            rel = Path(seq.path).resolve().relative_to(self.root.resolve())
            folder = self._cache_dirs[str(seq.path)] = self.frame_cache / _CACHE_VERSION / size / rel
        return folder / f"frame-{frame:06d}.{kind}.npy"

    def _image(self, seq: SequenceInfo, frame: int, gen: torch.Generator | None, cache: dict | None = None
               ) -> torch.Tensor:
        rgb = self._decoded(seq, frame, "color", cache)
        if self.color_jitter is None and self.shading is None:  # preprocess_image(rgb, None, self.mean), by table
            out = np.empty((3, *rgb.shape[:2]), np.float32)
            for c, plane in enumerate(cv2.split(rgb)):
                cv2.LUT(plane, self._lut[c], dst=out[c])
            return torch.from_numpy(out)
        image = image_to_float(rgb)
        if self.color_jitter is not None:
            image = self.color_jitter(image, generator=gen)
        if self.shading is not None:  # after the jitter: a lamp's pool on the jittered scene
            image = self.shading(image, gen)
        return normalize_image(image, self.mean)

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
        jittered = self.color_jitter is not None or self.jitter_params is not None or self.shading is not None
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
