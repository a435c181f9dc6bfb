"""Keyframe depth: the network's inverse depths rescaled from the loop's own baseline.

The refinement's translation is only as right as the inverse depth it is given, and a single
image's depth has a scale that is off by 0.5–0.66 on a few views (docs/model.md#keyframe-depth-stage-2; docs/history.md round 15). The servo loop
knows what a single pair does not: its own metric motion between frames (the robot's odometry,
:meth:`~vs_lightning.servo.controllers.Controller.odometry`). So it keeps earlier frames and
uses the latest at least ``baseline_mm`` away, the *keyframe*, to measure how far the network's
inverse depth of the current image is off, per image block (:func:`photometric_ratio`: the
current image's pixels warped into the keyframe with the known motion and the depth times a
scale — the refinement's own model and cost); the inverse depths of the current and the desired
image are multiplied by that ratio (:func:`apply_ratio`) before the rigid solve and the
refinement use them (:meth:`KeyframeDepth.correct`, a stage of
:class:`~vs_lightning.servo.cnn.controller.CNNPose`).

Frames: ``T_o_c`` is the current camera in the episode's odometry frame (its first camera),
``T_c_k`` the keyframe's camera in the current one's (OpenCV frames, metres).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["scale_steps", "photometric_ratio", "apply_ratio", "Keyframe", "KeyframeDepth"]


def scale_steps(clip: float) -> int:
    """How many scales :func:`photometric_ratio` tries in ``[1/clip, clip]``: an odd number (``s = 1``,
    the network's own depth, is one of them) at a spacing of ``ln 3 / 8`` (a factor 1.147) — 17 for
    a clip of 3, 21 for 4; at least 3 (below a clip of ≈ 1.23 the spacing is finer). A minimum at
    an end or within 2 % of an end's cost is not located, so the range that is measured ends a step
    or two inside the clip (≈ 3.3× for a clip of 4)."""
    return 1 + 2 * max(1, int(round(8 * np.log(float(clip)) / np.log(3.0))))


def photometric_ratio(refiner, current, keyframe, inv_depth, confidence, xi_ck, focal: float,
                      blocks: tuple[int, int] = (3, 4), clip: float = 4.0,
                      min_pixels: int = 100) -> tuple[np.ndarray, float] | None:
    """How far the network's inverse depth of the current image is from the keyframe's, by the images.

    The current image's pixels (the refinement's: :meth:`~vs_lightning.models.direct.DirectRefiner.reference`)
    are warped into the keyframe with the known motion and the inverse depth ``s·ρ``, for
    :func:`scale_steps` scales ``s`` log-spaced in ``[1/clip, clip]`` (×1.147 apart for any clip);
    the robust photometric cost of each (the refinement's Huber cost on the contrast-normalised
    images) is summed over the whole image and over each of ``blocks`` ``(rows, columns)`` image
    blocks, and each sum's minimum (a parabola
    through the best three, in log s) is that region's scale. Unlike a triangulation of the
    matcher's flow it measures with the same photometric model as the refinement that uses it.

    Args:
        refiner: the :class:`~vs_lightning.models.direct.DirectRefiner` (its image preparation,
            pixel selection and Huber threshold).
        current, keyframe: :class:`~vs_lightning.models.direct.PreparedImage` of the two images.
        inv_depth, confidence: ``(h, w)`` the network's maps of the current image.
        xi_ck: ``(6,)`` ``(t, θu)`` of ``T_c_k``, the keyframe's camera in the current's (odometry).
        focal: the network's focal length (input pixels).

    Returns:
        ``(ratio (h, w) float32, scale)``: each map cell's block scale (the whole image's where a
        block has fewer than ``min_pixels`` pixels or no located minimum), and the whole image's.
        None: too few pixels, or a whole-image cost without a located minimum inside ``[1/clip,
        clip]`` — flat, or still falling at an end (the images cannot tell the depth, or it is off by
        more than the clip): the network's depth is left as it is.
    """
    import cv2

    from vs_lightning.models.direct import rotation

    ref = refiner.reference(current, inv_depth, confidence, focal)
    if ref is None:
        return None
    W, H = ref.size
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    log_s = np.linspace(-np.log(clip), np.log(clip), scale_steps(clip))
    t = np.asarray(xi_ck[:3], np.float32)
    R = rotation(np.asarray(xi_ck[3:], np.float64)).astype(np.float32)
    # Rᵀ(x̄ − s·ρ·t) = Rᵀx̄ − s·Rᵀρt: two (N, 3) terms, then every scale by broadcasting
    fixed, moving = ref.xyz @ R, (ref.inv_depth[:, None] * t[None]) @ R
    sc = np.exp(log_s).astype(np.float32)[:, None]
    X, Y = fixed[None, :, 0] - sc * moving[None, :, 0], fixed[None, :, 1] - sc * moving[None, :, 1]
    z = np.maximum(fixed[None, :, 2] - sc * moving[None, :, 2], 1e-3)
    us, vs = X / z * focal + cx, Y / z * focal + cy
    inside = (us >= 0) & (us <= W - 1) & (vs >= 0) & (vs <= H - 1)
    r = cv2.remap(keyframe.grey, us.astype(np.float32), vs.astype(np.float32), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_REPLICATE) - ref.value[None]
    ar, hub = np.abs(r), float(refiner.huber)
    cost = np.where(ar <= hub, 0.5 * r * r, hub * (ar - 0.5 * hub)) * ref.weight[None]
    seen = inside.all(axis=0)  # pixels every scale keeps in view: the sums compare like with like
    u0, v0 = ref.xyz[:, 0] * focal + cx, ref.xyz[:, 1] * focal + cy
    rows, cols = blocks
    block = (np.minimum((v0 * rows / H).astype(int), rows - 1) * cols
             + np.minimum((u0 * cols / W).astype(int), cols - 1))
    onehot = np.eye(rows * cols, dtype=np.float32)[block] * seen[:, None]
    per_block = cost @ onehot  # (steps, blocks)
    counts = onehot.sum(axis=0)

    def minimum(c) -> float | None:
        k = int(np.argmin(c))
        # a minimum at an end of the range is not located (a cost still falling at the clip: blank or
        # repeated texture, or a depth off by more than the clip) and one that the cost does not rise
        # 2 % away from towards both ends is flat: neither is a measurement, the network's depth stays
        if not 0 < k < len(c) - 1 or c[k] >= 0.98 * min(c[0], c[-1]):
            return None
        den = c[k - 1] - 2 * c[k] + c[k + 1]  # a parabola through the best three
        off = 0.5 * (c[k - 1] - c[k + 1]) / den if den > 0 else 0.0
        return float(np.exp(log_s[k] + np.clip(off, -1, 1) * (log_s[1] - log_s[0])))

    if int(seen.sum()) < min_pixels:
        return None
    scale = minimum(per_block.sum(axis=1))
    if scale is None:
        return None
    each = [minimum(per_block[:, b]) if counts[b] >= min_pixels else None for b in range(rows * cols)]
    grid = np.array([scale if e is None else e for e in each], np.float32).reshape(rows, cols)
    h, w = np.shape(inv_depth)
    at_v = np.minimum((np.arange(h) + 0.5) * rows / h, rows - 1).astype(int)
    at_u = np.minimum((np.arange(w) + 0.5) * cols / w, cols - 1).astype(int)
    return grid[at_v][:, at_u], scale


def apply_ratio(maps, ratio: np.ndarray, scale: float, desired: bool = True):
    """The matcher's maps ``(flow, inv_depth, confidence)`` (each ``(B, ·, h, w)``: row 0 current →
    desired, from a symmetric network row 1 desired → current) with the inverse depths times
    :func:`keyframe_ratio`'s ``ratio`` ``(h, w)``: row 0 cell by cell; with ``desired``, row 1 (the
    desired image's cells) at the point of the current image row 1's flow puts each (``scale``
    outside it); without, row 1 keeps the network's depth."""
    import cv2

    flow, rho, conf = maps
    rho = np.array(rho, copy=True)
    rho[0, 0] = rho[0, 0] * ratio
    if desired and rho.shape[0] > 1:
        h, w = ratio.shape
        jy, jx = np.mgrid[0:h, 0:w].astype(np.float32)
        at = cv2.remap(np.ascontiguousarray(ratio, np.float32), jx + np.asarray(flow[1, 0], np.float32),
                       jy + np.asarray(flow[1, 1], np.float32), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=float(scale))
        rho[1, 0] = rho[1, 0] * at
    return flow, rho, conf


@dataclass(eq=False)  # frames are compared by identity
class Keyframe:
    """A frame the loop kept: its :class:`~vs_lightning.models.direct.PreparedImage` ``image`` and
    ``T_o_c`` (4, 4), its camera in the episode's odometry frame."""
    image: object
    T_o_c: np.ndarray


@dataclass
class KeyframeDepth:
    """The loop's keyframes and the inverse depths they give (see the module docstring); its
    fields are ``controller.keyframe_depth``'s settings and their defaults.

    ``enabled``: the stage's switch. ``baseline_mm``: a kept frame is a keyframe once the camera
    is at least this far from it (by odometry). ``spacing_mm``: a network run's frame is kept when
    the camera is this far from the last kept one. ``refresh_mm``: the depth is measured again when
    the camera moved this far since the last measurement, or the keyframe changed; between, the
    last ratio map is reused (a few millimetres shift the cells by a small fraction of one).
    ``blocks`` ``[rows, columns]``: image blocks, each with its own scale. ``clip``: the ratio to
    the network's depth is held to ``[1/clip, clip]``. ``max_pixels``: the measurement's pixel
    budget (the strongest gradients; null: the refinement's). ``desired``: the desired image's
    inverse depth is rescaled too, through the flow (:func:`apply_ratio`)."""
    enabled: bool = True
    baseline_mm: float = 30.0
    spacing_mm: float = 5.0
    refresh_mm: float = 5.0
    blocks: List[int] = field(default_factory=lambda: [3, 4])
    clip: float = 4.0
    max_pixels: Optional[int] = 6000
    desired: bool = True

    def __post_init__(self) -> None:
        where = "controller.keyframe_depth"
        for name in ("baseline_mm", "spacing_mm", "refresh_mm"):
            if not getattr(self, name) > 0:
                raise VSLightningError(f"{where}.{name}={getattr(self, name)!r}: expected a number > 0")
        if not 1 < self.clip < 1e3:
            raise VSLightningError(f"{where}.clip={self.clip!r}: expected a factor > 1 (and < 1000)")
        if self.max_pixels is not None and self.max_pixels < 50:
            raise VSLightningError(f"{where}.max_pixels={self.max_pixels!r}: expected a whole number >= 50 or null "
                                   "(the refinement's)")
        b = list(self.blocks)
        if len(b) != 2 or not all(n >= 1 for n in b):
            raise VSLightningError(f"{where}.blocks={b!r}: expected [rows, columns], whole numbers >= 1")
        self.blocks = [int(b[0]), int(b[1])]
        self.reset()

    def reset(self) -> None:
        """A new episode: no frames, the odometry frame at the current camera."""
        self.frames: list[Keyframe] = []
        self.T_o_c = np.eye(4)
        self._ratio = None  # (keyframe, T_o_c at the measurement, ratio, scale)
        #: this episode's depth measurements against a keyframe, kept frames, and the last scale
        self.measurements, self.kept, self.scale = 0, 0, None

    def moved(self, T_prev_c) -> None:
        """The camera moved: ``T_prev_c`` (4, 4), the new camera in the previous one's frame (the
        robot's odometry over one iteration)."""
        self.T_o_c = self.T_o_c @ np.asarray(T_prev_c, np.float64)

    def keep_only(self, image, T_c_k) -> None:
        """Start from one kept frame: ``image`` (a prepared image) seen from ``T_c_k`` (4, 4) in the
        current camera's frame (the contraction diagnostic's single pairs with a keyframe)."""
        self.reset()
        self.frames = [Keyframe(image, np.asarray(T_c_k, np.float64))]

    @property
    def rescaled(self) -> bool:
        """Whether the last :meth:`correct` rescaled the depth (else the images told no scale)."""
        return self._ratio is not None

    def _mm_from(self, T_o_k) -> float:
        return 1000.0 * float(np.linalg.norm(T_o_k[:3, 3] - self.T_o_c[:3, 3]))

    def keyframe(self) -> Keyframe | None:
        """The most recent kept frame at least ``baseline_mm`` from the camera (None: none yet; a
        micrometre's tolerance: a keyframe placed at exactly that distance is one)."""
        for k in reversed(self.frames):
            if self._mm_from(k.T_o_c) >= self.baseline_mm - 1e-3:
                return k
        return None

    def _ratio_against(self, key: Keyframe, current, maps, refiner, focal: float):
        from vs_lightning.geometry import invert_transform, matrix_to_axis_angle

        T_c_k = invert_transform(self.T_o_c) @ key.T_o_c
        xi = np.concatenate([T_c_k[:3, 3], matrix_to_axis_angle(T_c_k[None, :3, :3])[0]])
        self.measurements += 1
        if self.max_pixels is not None and self.max_pixels != refiner.max_pixels:
            refiner = dataclasses.replace(refiner, max_pixels=self.max_pixels)  # its own pixel budget
        return photometric_ratio(refiner, current, key.image, maps[1][0, 0], maps[2][0, 0], xi, focal,
                                 tuple(self.blocks), self.clip)

    def correct(self, maps, current, refiner, focal: float):
        """The network's maps ``(flow, inv_depth, confidence)`` of (current, desired) with the
        keyframe's inverse depths (as they are where there is no keyframe yet). ``current``: the
        current image prepared by ``refiner`` (the :class:`~vs_lightning.models.direct.DirectRefiner`,
        whose model and cost measure the depth); ``focal``: the network's (input pixels). Keeps the
        frame when it is ``spacing_mm`` from the last kept one."""
        key = self.keyframe()
        last = self._ratio
        if key is not None and (last is None or last[0] is not key or self._mm_from(last[1]) >= self.refresh_mm):
            got = self._ratio_against(key, current, maps, refiner, focal)
            self._ratio = None if got is None else (key, self.T_o_c.copy(), *got)
        if key is not None and self._ratio is not None:
            self.scale = self._ratio[3]
            maps = apply_ratio(maps, self._ratio[2], self._ratio[3], self.desired)
        if not self.frames or self._mm_from(self.frames[-1].T_o_c) >= self.spacing_mm:
            if key is not None:  # frames before the keyframe are further from every later camera
                self.frames = self.frames[self.frames.index(key):]
            self.frames.append(Keyframe(current, self.T_o_c.copy()))
            self.kept += 1
        return maps
