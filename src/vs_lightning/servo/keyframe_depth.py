"""Depth from the loop's own baseline: the network's inverse depths rescaled by a frame it kept.

The refinement's translation is only as right as the inverse depth it is given, and a single
image's depth has a scale that is off by 0.5–0.66 on a few views (docs/model.md, round 15). The
servo loop knows what a single pair does not: its own metric motion between frames (the robot's
odometry, :meth:`~vs_lightning.servo.controllers.Controller.odometry`). So it keeps earlier
frames and uses the latest at least ``baseline_mm`` away, the *keyframe*, to measure how far the
network's inverse depth of the current image is off — a ratio map — in one of two ways:

- ``photometric`` (the default, :func:`photometric_ratio`): the current image's pixels warped into
  the keyframe with the known motion and the network's depth times a scale, the scale of each
  image block the one whose photometric cost is lowest — the refinement's own model and cost;
- ``flow`` (:func:`keyframe_ratio`): the network's matcher on (current, keyframe) and the known
  motion triangulate each 1/4-grid cell (``flow = ρ·a + b``, :func:`triangulated_inverse_depth`).

The network's inverse depths of the current and the desired image are multiplied by that ratio
(:func:`apply_ratio`) before the network's rigid solve and the refinement use them
(:class:`KeyframeDepth`, called by the ONNX estimator's ``predict_pose``). The contraction
diagnostic's view of the same: ``benchmarks/baseline_depth.py`` and ``diagnose.py keyframe_mm=``
(:class:`KeyframePairs`).

Frames: ``T_o_c`` is the current camera in the episode's odometry frame (its first camera),
``T_c_k`` the keyframe's camera in the current one's (OpenCV frames, metres).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["triangulated_inverse_depth", "depth_scale", "keyframe_ratio", "apply_ratio", "photometric_ratio",
           "KEYFRAME_FIELDS", "METHODS", "KeyframeDepth", "Keyframe", "KeyframePairs"]


def triangulated_inverse_depth(flow, xi_ab, grid_uv, focal: float, cell) -> tuple[np.ndarray, np.ndarray]:
    """Inverse depth of image A's map cells from the flow A → B and the known motion.

    Args:
        flow: ``(2, h, w)`` the matcher's flow A → B, in map cells ``(x, y)``.
        xi_ab: ``(6,)`` ``(t, θu)`` of ``T_a_b`` (camera B in camera A's frame; metres, radians).
        grid_uv: ``(2, h, w)`` the cells' centres, input pixels relative to the principal point.
        focal: the network's focal length (input pixels).
        cell: ``(cell_v, cell_u)`` input pixels per map cell.

    Returns:
        ``rho (h, w)`` float32 1/m — per cell the least-squares ρ of ``flow = ρ·a + b`` (``a``, ``b``
        the translation's and the rotation's parts of the point's interaction matrix, normalised
        units) — and ``sensitivity (h, w)`` float32: ``|a|·focal``, the flow in input pixels one
        unit of inverse depth makes (small near the epipole, where ρ is not observed).
    """
    from vs_lightning.camera import point_interaction_matrix

    x, y = (np.asarray(grid_uv, np.float64) / focal).reshape(2, -1)
    obs = np.asarray(flow, np.float64).reshape(2, -1).T * (np.array([cell[1], cell[0]], np.float64) / focal)
    xi = np.asarray(xi_ab, np.float64)
    L = point_interaction_matrix(x, y, np.ones_like(x))  # (N, 2, 6) at ρ = 1: the translation part scales with ρ
    a, b = L[..., :3] @ xi[:3], L[..., 3:] @ xi[3:]
    aa = np.sum(a * a, axis=1)
    rho = np.sum(a * (obs - b), axis=1) / np.maximum(aa, 1e-12)
    shape = np.shape(flow)[1:]
    return rho.reshape(shape).astype(np.float32), (np.sqrt(aa) * focal).reshape(shape).astype(np.float32)


def depth_scale(rho_tri: np.ndarray, rho_net: np.ndarray, confidence: np.ndarray, sensitivity: np.ndarray,
                min_sensitivity_px: float = 0.5) -> float | None:
    """The per-view scale ``s`` with ``s·rho_net ≈ rho_tri``: the median of ``log(rho_tri / rho_net)``
    weighted by the network's confidence × the triangulation's sensitivity², over cells that are
    observed (``sensitivity ≥ min_sensitivity_px``) with both depths positive. All maps ``(h, w)``.
    None: fewer than 10 such cells (no scale to tell)."""
    ok = (rho_tri > 0) & (rho_net > 0) & (confidence > 0) & (sensitivity >= min_sensitivity_px)
    if int(ok.sum()) < 10:
        return None
    r = np.log(rho_tri[ok] / rho_net[ok]).astype(np.float64)
    w = (confidence[ok] * sensitivity[ok] ** 2).astype(np.float64)
    order = np.argsort(r)
    c = np.cumsum(w[order])
    return float(np.exp(r[order][np.searchsorted(c, 0.5 * c[-1])]))


def keyframe_ratio(flow_ck, xi_ck, inv_depth, confidence, solver: dict, min_sensitivity_px: float = 0.5,
                   clip: float = 4.0) -> tuple[np.ndarray, float] | None:
    """How far the network's inverse depth of the current image is from a triangulation, cell by cell.

    Args:
        flow_ck: ``(2, h, w)`` the matcher's flow current → keyframe (map cells).
        xi_ck: ``(6,)`` ``(t, θu)`` of ``T_c_k``, the keyframe's camera in the current's (odometry).
        inv_depth, confidence: ``(h, w)`` the network's maps of the current image.
        solver: the network's solve settings (``grid_uv``, ``focal``, ``cell``).

    Returns:
        ``(ratio (h, w) float32, scale)``: ``triangulated / network`` where the cell is observed
        (``sensitivity ≥ min_sensitivity_px``), elsewhere the view's scale (:func:`depth_scale`);
        all held to ``[1/clip, clip]``. None where no scale can be told.
    """
    rho_tri, sens = triangulated_inverse_depth(flow_ck, xi_ck, solver["grid_uv"], float(solver["focal"]),
                                               solver["cell"])
    s = depth_scale(rho_tri, inv_depth, confidence, sens, min_sensitivity_px)
    if s is None:
        return None
    s = float(np.clip(s, 1.0 / clip, clip))
    ratio = np.full(np.shape(inv_depth), s, np.float32)
    ok = (sens >= min_sensitivity_px) & (inv_depth > 0) & (rho_tri > 0)  # a non-positive depth: a wrong match
    ratio[ok] = np.clip(rho_tri[ok] / inv_depth[ok], 1.0 / clip, clip)
    return ratio, s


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

    from vs_lightning.models.direct import _rotation

    ref = refiner.reference(current, inv_depth, confidence, focal)
    if ref is None:
        return None
    W, H = ref.size
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    log_s = np.linspace(-np.log(clip), np.log(clip), scale_steps(clip))
    t = np.asarray(xi_ck[:3], np.float32)
    R = _rotation(np.asarray(xi_ck[3:], np.float64)).astype(np.float32)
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
    """A frame the loop kept: what the method compares with — ``image``, the network input's
    encoder outputs (``flow``) or its :class:`~vs_lightning.models.direct.PreparedImage`
    (``photometric``) — and ``T_o_c`` (4, 4), its camera in the episode's odometry frame."""
    image: object
    T_o_c: np.ndarray


#: ``controller.keyframe_depth`` (conf/controller/cnn.yaml's defaults; docs/model.md round 16)
KEYFRAME_FIELDS = {"enabled": True, "method": "photometric", "baseline_mm": 30.0, "spacing_mm": 5.0,
                   "refresh_mm": 5.0, "blocks": [3, 4], "min_sensitivity_px": 0.5, "clip": 4.0,
                   "max_pixels": 6000, "desired": True}
#: how the keyframe measures the depth: ``photometric`` (:func:`photometric_ratio`, per image block)
#: or ``flow`` (the matcher's flow triangulated, per cell: :func:`keyframe_ratio`)
METHODS = ("photometric", "flow")


@dataclass
class KeyframeDepth:
    """The loop's keyframes and the inverse depths they give (see the module docstring).

    ``method``: :data:`METHODS`. ``baseline_mm``: a kept frame is a keyframe once the camera is at
    least this far from it (by odometry). ``spacing_mm``: a network run's frame is kept when the
    camera is this far from the last kept one. ``refresh_mm``: the depth is measured again when
    the camera moved this far since the last measurement, or the keyframe changed; between, the
    last ratio map is reused (a few millimetres shift the cells by a small fraction of one).
    ``blocks`` ``(rows, columns)``: the photometric method's image blocks, each with its own scale.
    ``min_sensitivity_px``: the flow method's (:func:`keyframe_ratio`). ``clip``: the ratio to the
    network's depth is held to ``[1/clip, clip]``. ``max_pixels``: the photometric method's pixel
    budget (the strongest gradients; None: the refinement's, ``controller.photometric.max_pixels``).
    ``desired``: the desired image's inverse depth is rescaled too, through the flow (:func:`apply_ratio`).
    """
    enabled: bool = True
    method: str = "photometric"
    baseline_mm: float = 30.0
    spacing_mm: float = 5.0
    refresh_mm: float = 5.0
    blocks: tuple = (3, 4)
    min_sensitivity_px: float = 0.5
    clip: float = 4.0
    max_pixels: int | None = 6000
    desired: bool = True

    def __post_init__(self) -> None:
        where = "controller.keyframe_depth"
        for name in ("enabled", "desired"):
            if not isinstance(getattr(self, name), bool):
                raise VSLightningError(f"{where}.{name}={getattr(self, name)!r}: expected true or false")
        if self.method not in METHODS:
            raise VSLightningError(f"{where}.method={self.method!r}: expected one of {', '.join(METHODS)}")
        for name in ("baseline_mm", "spacing_mm", "refresh_mm", "min_sensitivity_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise VSLightningError(f"{where}.{name}={v!r}: expected a number > 0")
        if isinstance(self.clip, bool) or not isinstance(self.clip, (int, float)) or not 1 < self.clip < 1e3:
            raise VSLightningError(f"{where}.clip={self.clip!r}: expected a factor > 1 (and < 1000)")
        px = self.max_pixels
        if px is not None and (isinstance(px, bool) or not isinstance(px, (int, float)) or px != int(px) or px < 50):
            raise VSLightningError(f"{where}.max_pixels={px!r}: expected a whole number >= 50 or null "
                                   "(the refinement's)")
        self.max_pixels = None if px is None else int(px)
        try:  # a list, a tuple or Hydra's ListConfig
            b = None if isinstance(self.blocks, str) else list(self.blocks)
        except TypeError:
            b = None
        if b is None or len(b) != 2 or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in b):
            raise VSLightningError(f"{where}.blocks={self.blocks!r}: expected [rows, columns], whole numbers >= 1")
        self.blocks = (b[0], b[1])
        self.reset()

    @classmethod
    def from_settings(cls, settings) -> "KeyframeDepth":
        """The keyframes of a ``controller.keyframe_depth`` mapping (None: :data:`KEYFRAME_FIELDS`,
        the defaults: on); a bad key is one clear error naming the setting."""
        fields = dict(KEYFRAME_FIELDS, **dict(settings or {}))
        unknown = sorted(set(fields) - set(KEYFRAME_FIELDS))
        if unknown:
            raise VSLightningError(f"controller.keyframe_depth: unknown setting(s) {', '.join(unknown)}; "
                                   f"expected {', '.join(KEYFRAME_FIELDS)}")
        return cls(**fields)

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

    def _mm_from(self, T_o_k) -> float:
        return 1000.0 * float(np.linalg.norm(T_o_k[:3, 3] - self.T_o_c[:3, 3]))

    def keyframe(self) -> Keyframe | None:
        """The most recent kept frame at least ``baseline_mm`` from the camera (None: none yet; a
        micrometre's tolerance: a keyframe placed at exactly that distance is one)."""
        for k in reversed(self.frames):
            if self._mm_from(k.T_o_c) >= self.baseline_mm - 1e-3:
                return k
        return None

    def image_of(self, x, estimator, prepared=None):
        """What a keyframe keeps of the network input ``x`` ``(1, 3, H, W)`` (:class:`Keyframe`;
        ``prepared``: its :meth:`~vs_lightning.models.direct.DirectRefiner.prepare`, if made already)."""
        if self.method == "flow":
            return estimator._encoder.run(None, {"image": x})
        return prepared if prepared is not None else estimator.direct.prepare(x[0])

    def ratio(self, maps, x, estimator, key: Keyframe, prepared=None):
        """:func:`photometric_ratio` or :func:`keyframe_ratio` of the current input ``x`` against
        ``key`` (None: nothing to tell); ``prepared`` as :meth:`image_of`'s."""
        from vs_lightning.geometry import invert_transform, matrix_to_axis_angle

        T_c_k = invert_transform(self.T_o_c) @ key.T_o_c
        xi = np.concatenate([T_c_k[:3, 3], matrix_to_axis_angle(T_c_k[None, :3, :3])[0]])
        self.measurements += 1
        solver = estimator.meta["solver"]
        if self.method == "flow":
            flow_ck = estimator._match(x, *key.image)[0][0]
            return keyframe_ratio(flow_ck, xi, maps[1][0, 0], maps[2][0, 0], solver, self.min_sensitivity_px,
                                  self.clip)
        current = prepared if prepared is not None else estimator.direct.prepare(x[0])
        refiner = estimator.direct
        if self.max_pixels is not None and self.max_pixels != refiner.max_pixels:
            refiner = dataclasses.replace(refiner, max_pixels=self.max_pixels)  # its own pixel budget
        return photometric_ratio(refiner, current, key.image, maps[1][0, 0],
                                 maps[2][0, 0], xi, float(solver["focal"]), self.blocks, self.clip)

    def correct(self, maps, x, estimator, prepared=None):
        """The matcher's maps of (current, desired) with the keyframe's inverse depths (as they
        are where there is no keyframe yet); ``x`` ``(1, 3, H, W)`` the current network input,
        ``estimator`` the :class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator` (its
        encoder, matcher, refiner and solve settings), ``prepared`` as :meth:`image_of`'s. Keeps the
        frame when it is ``spacing_mm`` from the last kept one."""
        key = self.keyframe()
        last = self._ratio
        measure = key is not None and (last is None or last[0] is not key
                                       or self._mm_from(last[1]) >= self.refresh_mm)
        keep = not self.frames or self._mm_from(self.frames[-1].T_o_c) >= self.spacing_mm
        if prepared is None and self.method == "photometric" and (measure or keep):
            prepared = estimator.direct.prepare(x[0])  # once, for the measurement and the keeping
        if measure:
            got = self.ratio(maps, x, estimator, key, prepared)
            self._ratio = None if got is None else (key, self.T_o_c.copy(), *got)
        if key is not None and self._ratio is not None:
            self.scale = self._ratio[3]
            maps = apply_ratio(maps, self._ratio[2], self._ratio[3], self.desired)
        if keep:
            if key is not None:  # frames before the keyframe are further from every later camera
                self.frames = self.frames[self.frames.index(key):]
            self.frames.append(Keyframe(self.image_of(x, estimator, prepared), self.T_o_c.copy()))
            self.kept += 1
        return maps


class KeyframePairs:
    """A :class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator` with keyframe depth, one
    pair at a time with its own keyframe: the contraction diagnostic's view of the loop's
    estimator (``diagnose.py keyframe_mm=20``). ``predict_batch(currents, desireds, keyframes=)``:
    ``keyframes[i]`` is ``(rgb, T_c_k)`` — a uint8 (H, W, 3) image of pair ``i``'s scene from a
    camera at ``T_c_k`` (4, 4) in the current camera's frame, as the loop's odometry knows it —
    or None (the pair is estimated as a single pair)."""

    def __init__(self, estimator, keyframes: KeyframeDepth):
        self.estimator, self.keyframes = estimator, keyframes
        self.name = getattr(estimator, "name", "cnn")
        estimator.keyframes = keyframes
        #: pairs given a keyframe, and of them those whose depth it rescaled (the rest: flat images)
        self.with_keyframe, self.rescaled = 0, 0

    def __getattr__(self, name):
        if name in ("estimator", "keyframes"):
            raise AttributeError(name)
        return getattr(self.estimator, name)

    def predict(self, current_rgb, desired_rgb, keyframe=None) -> np.ndarray:
        """``T_c_cs`` (4, 4) of one pair, with ``keyframe`` ``(rgb, T_c_k)`` or None."""
        est = self.estimator
        if desired_rgb is not est._desired_rgb:
            est.set_desired(desired_rgb)  # resets the keyframes
        self.keyframes.reset()
        if keyframe is not None:
            rgb, T_c_k = keyframe
            image = self.keyframes.image_of(est._input(rgb, "keyframe"), est)
            self.keyframes.frames = [Keyframe(image, np.asarray(T_c_k, np.float64))]  # the current camera: T_o_c = I
            self.with_keyframe += 1
        T = est.predict(current_rgb)
        self.rescaled += self.keyframes._ratio is not None
        return T

    def predict_batch(self, currents, desireds, keyframes=None) -> np.ndarray:
        """``(N, 4, 4)`` float64 ``T_c_cs`` of N pairs (see the class docstring)."""
        keyframes = [None] * len(currents) if keyframes is None else keyframes
        if not len(currents) == len(desireds) == len(keyframes):
            raise VSLightningError(f"predict_batch: {len(currents)} current images, {len(desireds)} desired images "
                                   f"and {len(keyframes)} keyframes")
        return np.stack([self.predict(c, d, k) for c, d, k in zip(currents, desireds, keyframes)]) \
            if len(currents) else np.zeros((0, 4, 4))
