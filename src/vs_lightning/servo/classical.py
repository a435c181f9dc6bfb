"""Classical visual-servoing peers that use intrinsics and depth (DESIGN.md, "Servoing benchmark protocol").

All three follow the :class:`~vs_lightning.servo.controllers.Controller` interface and declare
``needs = {images, intrinsics, depth}``:

* :class:`PnPController` (``pnp``): keypoint matches between the current and the desired image,
  desired keypoints back-projected with the *desired* depth and ``K``, ``cv2.solvePnPRansac``
  → ``T_c_cs`` → the same PBVS law as ``cnn`` / ``oracle``.
* :class:`PhotometricController` (``photometric``): Collewet & Marchand 2011 direct photometric
  servoing — grey levels as features, luminance interaction matrix from the *desired* image's
  gradients and the *desired* depth (as ViSP's ``vpFeatureLuminance``), LM law with a μ schedule,
  coarse to fine (half resolution, then full).
* :class:`FlowIBVSController` (``flow_ibvs``): DFVS-style (Harish et al. 2020) — dense optical
  flow current → desired as the point-feature error on a pixel grid, point interaction matrices
  with the *current* depth, LM-style IBVS law with Tukey IRLS weights against wrong flow.

Known failure modes (no texture, too large a motion, lighting change) end the episode, never the
process: an iteration without a usable measurement commands zero velocity and is counted in
``info``; after ``max_failures`` consecutive such iterations :class:`VSLightningError` is raised
with the reason, which the runner records as the episode's failure.

Twists are ``[v, ω]`` in the current OpenCV camera frame, per iteration.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.controllers import (NEEDS_DEPTH, NEEDS_IMAGES, NEEDS_INTRINSICS, ControlOutput,
                                            Controller, Observation, PBVSController)
from vs_lightning.servo.laws import levenberg_marquardt_twist

__all__ = ["PnPController", "PhotometricController", "FlowIBVSController", "point_interaction_matrix",
           "luminance_interaction_matrix", "CLASSICAL_CONTROLLERS"]

_NEEDS = frozenset({NEEDS_IMAGES, NEEDS_INTRINSICS, NEEDS_DEPTH})


# ---------------------------------------------------------------------------- helpers
def _cv2():
    import cv2

    return cv2


def _gray(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB → (H, W) uint8 grey."""
    cv2 = _cv2()
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim == 2:
        return rgb.astype(np.uint8)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def _require(obs: Observation, who: str, depth: bool = True) -> None:
    if obs.rgb is None or obs.K is None or (depth and obs.depth is None):
        raise VSLightningError(f"{who} controller needs the image, the intrinsics K and the depth map "
                               "(the runner hands them over when the controller declares them in `needs`)")


def point_interaction_matrix(x: np.ndarray, y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Interaction matrices of normalised image points (Chaumette & Hutchinson 2006).

    Args:
        x, y: (N,) normalised coordinates ``((u − cx)/fx, (v − cy)/fy)``.
        Z: (N,) depths (m) of the points in the camera frame.

    Returns:
        (N, 2, 6): rows ``L_x = [−1/Z, 0, x/Z, xy, −(1+x²), y]`` and
        ``L_y = [0, −1/Z, y/Z, 1+y², −xy, −x]`` (twist order ``[v, ω]``).
    """
    x, y, iz = np.asarray(x, np.float64), np.asarray(y, np.float64), 1.0 / np.asarray(Z, np.float64)
    zero = np.zeros_like(x)
    Lx = np.stack([-iz, zero, x * iz, x * y, -(1 + x * x), y], axis=-1)
    Ly = np.stack([zero, -iz, y * iz, 1 + y * y, -x * y, -x], axis=-1)
    return np.stack([Lx, Ly], axis=-2)


def luminance_interaction_matrix(Ix: np.ndarray, Iy: np.ndarray, x: np.ndarray, y: np.ndarray,
                                 Z: np.ndarray) -> np.ndarray:
    """Collewet & Marchand's ``L_I = −(∇I_x L_x + ∇I_y L_y)``, (N, 6).

    ``Ix, Iy`` are the image gradients w.r.t. the *normalised* coordinates (i.e. ``fx ∂I/∂u``,
    ``fy ∂I/∂v``).
    """
    L = point_interaction_matrix(x, y, Z)
    return -(np.asarray(Ix, np.float64)[:, None] * L[:, 0] + np.asarray(Iy, np.float64)[:, None] * L[:, 1])


def _clip_twist(twist: np.ndarray, max_step_m: float | None, max_step_deg: float | None) -> np.ndarray:
    """Saturate the translation and rotation parts of a twist (direction kept)."""
    v, w = twist[:3].copy(), twist[3:].copy()
    if max_step_m is not None and np.linalg.norm(v) > max_step_m:
        v *= max_step_m / np.linalg.norm(v)
    if max_step_deg is not None and np.degrees(np.linalg.norm(w)) > max_step_deg:
        w *= np.radians(max_step_deg) / np.linalg.norm(w)
    return np.concatenate([v, w])


def _valid_depth_mask(depth: np.ndarray, max_jump: float) -> np.ndarray:
    """Pixels whose 3×3 neighbourhood has a surface everywhere and no depth discontinuity."""
    cv2 = _cv2()
    d = depth.astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    lo, hi = cv2.erode(d, k), cv2.dilate(d, k)
    return (lo > 0) & (hi - lo < max_jump * np.maximum(lo, 1e-6))


class _FailureCounter:
    """Counts iterations without a usable measurement; raises after ``limit`` in a row."""

    def __init__(self, who: str, limit: int):
        self.who, self.limit = who, int(limit)
        self.total = self.run = 0

    def reset(self) -> None:
        self.total = self.run = 0

    def ok(self) -> None:
        self.run = 0

    def fail(self, reason: str) -> None:
        self.total += 1
        self.run += 1
        if self.limit > 0 and self.run >= self.limit:
            raise VSLightningError(f"{self.who}: {reason} for {self.run} iterations in a row")


# ---------------------------------------------------------------------------- PnP
_DETECTORS = ("orb", "akaze", "sift")


@dataclass
class PnPEstimate:
    """What :meth:`PnPController.estimate` measured this iteration."""

    T_c_cs: np.ndarray | None
    n_keypoints: int = 0
    n_matches: int = 0
    n_inliers: int = 0
    reprojection_px: float = float("nan")  # mean PnP residual of the inliers
    feature_error_px: float = float("nan")  # mean |p_current − p_desired| of the inlier matches
    reason: str = ""


class PnPController(PBVSController):
    """Keypoint matches + desired depth → PnP-RANSAC → ``T_c_cs`` → PBVS.

    Args:
        detector: ``"sift"`` (default), ``"orb"`` or ``"akaze"``. SIFT is the default because
            at 160×120 ORB finds few correct matches on VSSD's fine, repetitive textures
            (vssd/house, easy, 10 episodes: ORB 80 % success / 30 % precise in 41 iterations on
            average, AKAZE 80 % / 40 %, SIFT 90 % / 90 % in 14).
        n_features: keypoints per image (ORB/SIFT).
        upsample: detect on the image resized by this factor (160×120 has few features);
            keypoints are mapped back to original pixels.
        ratio: Lowe ratio test threshold (≤ 0 disables it).
        cross_check: keep only mutual best matches (in addition to the ratio test).
        min_inliers: fewer PnP inliers → no estimate this iteration (zero twist, counted).
        ransac_px: RANSAC inlier threshold in original pixels.
        max_failures: consecutive iterations without an estimate before the episode fails
            (``VSLightningError``); 0 never fails fast.
        gain, stop_translation_m, stop_rotation_deg, stop_patience, max_step_m, max_step_deg:
            the shared PBVS law and its stop test (estimated pose error small for
            ``stop_patience`` iterations), see :class:`PBVSController`.
        stop_feature_px: the stop test also holds when the mean inlier feature displacement
            (current vs desired keypoints) is below this many pixels (0 disables it).
        max_depth_jump: reject desired keypoints on depth discontinuities (relative 3×3 range).
    """

    name = "pnp"
    needs = _NEEDS

    def __init__(self, detector: str = "sift", n_features: int = 1000, upsample: float = 1.5, ratio: float = 0.8,
                 cross_check: bool = True, min_inliers: int = 8, ransac_px: float = 1.5, max_failures: int = 10,
                 gain: float = 0.3, stop_translation_m: float = 0.002, stop_rotation_deg: float = 0.2,
                 stop_patience: int = 3, max_step_m: float = 0.05, max_step_deg: float = 5.0,
                 stop_feature_px: float = 0.3, max_depth_jump: float = 0.1):
        super().__init__(gain, stop_translation_m, stop_rotation_deg, stop_patience, max_step_m, max_step_deg)
        detector = str(detector).lower()
        if detector not in _DETECTORS:
            raise VSLightningError(f"controller.detector={detector!r}: expected one of {list(_DETECTORS)}")
        if upsample < 1:
            raise VSLightningError(f"controller.upsample={upsample}: expected >= 1")
        if min_inliers < 4:
            raise VSLightningError(f"controller.min_inliers={min_inliers}: PnP needs at least 4 points")
        self.detector_name, self.n_features, self.upsample = detector, int(n_features), float(upsample)
        self.ratio, self.cross_check, self.min_inliers = float(ratio), bool(cross_check), int(min_inliers)
        self.ransac_px, self.stop_feature_px, self.max_depth_jump = float(ransac_px), float(stop_feature_px), float(max_depth_jump)
        self._failures = _FailureCounter("pnp", max_failures)
        self._detector, self._norm = self._make_detector()
        self._des_pts = self._des_uv = self._des_desc = None
        self._K = None

    def _make_detector(self):
        cv2 = _cv2()
        if self.detector_name == "orb":
            # few pyramid levels and a low FAST threshold: textures at 160×120 are fine and low contrast
            return cv2.ORB_create(nfeatures=self.n_features, scaleFactor=1.2, nlevels=4, edgeThreshold=31,
                                  patchSize=31, fastThreshold=5), cv2.NORM_HAMMING
        if self.detector_name == "akaze":
            return cv2.AKAZE_create(threshold=1e-4), cv2.NORM_HAMMING
        # a low contrast threshold: the VSSD textures are low-contrast at 160×120
        return cv2.SIFT_create(nfeatures=self.n_features, contrastThreshold=0.01), cv2.NORM_L2

    def _detect(self, rgb: np.ndarray):
        """Keypoints (N, 2) in original OpenCV pixels and their descriptors."""
        cv2 = _cv2()
        g = _gray(rgb)
        s = self.upsample
        if s != 1:
            g = cv2.resize(g, (int(round(g.shape[1] * s)), int(round(g.shape[0] * s))), interpolation=cv2.INTER_CUBIC)
        kps, desc = self._detector.detectAndCompute(g, None)
        if desc is None or not kps:
            return np.zeros((0, 2)), None
        uv = np.array([kp.pt for kp in kps], np.float64)
        sx, sy = g.shape[1] / rgb.shape[1], g.shape[0] / rgb.shape[0]
        uv = np.stack([(uv[:, 0] + 0.5) / sx - 0.5, (uv[:, 1] + 0.5) / sy - 0.5], axis=1)
        return uv, desc

    def reset(self, desired: Observation) -> None:
        super().reset(desired)
        _require(desired, "pnp")
        cv2 = _cv2()
        self._failures.reset()
        self._K = np.asarray(desired.K, np.float64)
        uv, desc = self._detect(desired.rgb)
        depth = np.asarray(desired.depth, np.float32)
        ok = np.zeros(len(uv), bool)
        if len(uv):
            valid = _valid_depth_mask(depth, self.max_depth_jump)
            iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, depth.shape[1] - 1)
            iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, depth.shape[0] - 1)
            ok = valid[iv, iu]
        if ok.sum() < self.min_inliers:
            raise VSLightningError(f"pnp: only {int(ok.sum())} desired keypoints with depth "
                                   f"(need >= {self.min_inliers}); the desired view lacks texture")
        uv = uv[ok]
        Z = cv2.remap(depth, uv[:, 0].astype(np.float32)[:, None], uv[:, 1].astype(np.float32)[:, None],
                      cv2.INTER_LINEAR)[:, 0].astype(np.float64)
        K = self._K
        x, y = (uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1]
        self._des_pts = np.stack([x * Z, y * Z, Z], axis=1)
        self._des_uv, self._des_desc = uv, desc[ok]

    def _match(self, desc: np.ndarray) -> np.ndarray:
        """(M, 2) index pairs (current, desired)."""
        cv2 = _cv2()
        bf = cv2.BFMatcher(self._norm)
        knn = bf.knnMatch(desc, self._des_desc, k=2)
        pairs = []
        for m in knn:
            if not m:
                continue
            if self.ratio > 0 and len(m) == 2 and m[0].distance > self.ratio * m[1].distance:
                continue
            pairs.append((m[0].queryIdx, m[0].trainIdx))
        pairs = np.asarray(pairs, int).reshape(-1, 2)
        if self.cross_check and len(pairs):
            back = bf.match(self._des_desc, desc)
            best = np.full(len(self._des_desc), -1)
            for m in back:
                best[m.queryIdx] = m.trainIdx
            pairs = pairs[best[pairs[:, 1]] == pairs[:, 0]]
        return pairs

    def estimate(self, current: Observation) -> PnPEstimate:
        cv2 = _cv2()
        _require(current, "pnp", depth=False)
        uv, desc = self._detect(current.rgb)
        if desc is None or len(uv) < self.min_inliers:
            return PnPEstimate(None, len(uv), reason="too few keypoints")
        pairs = self._match(desc)
        if len(pairs) < self.min_inliers:
            return PnPEstimate(None, len(uv), len(pairs), reason="too few matches")
        obj = self._des_pts[pairs[:, 1]]
        img = uv[pairs[:, 0]]
        K = self._K
        try:
            ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, K, None, iterationsCount=200,
                                                     reprojectionError=self.ransac_px, confidence=0.999,
                                                     flags=cv2.SOLVEPNP_SQPNP)
            if not ok or inl is None or len(inl) < self.min_inliers:
                return PnPEstimate(None, len(uv), len(pairs), 0 if inl is None else len(inl),
                                   reason="too few inliers")
            inl = inl[:, 0]
            rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], K, None, rvec, tvec)
            proj, _ = cv2.projectPoints(obj[inl], rvec, tvec, K, None)
        except cv2.error as exc:  # degenerate point sets
            return PnPEstimate(None, len(uv), len(pairs), reason=f"PnP failed ({str(exc).strip().splitlines()[-1]})")
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            return PnPEstimate(None, len(uv), len(pairs), len(inl), reason="non-finite PnP pose")
        reproj = float(np.mean(np.linalg.norm(proj[:, 0] - img[inl], axis=1)))
        feat = float(np.mean(np.linalg.norm(img[inl] - self._des_uv[pairs[inl, 1]], axis=1)))
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec[:, 0]
        # PnP returns the pose of the desired-frame points in the current camera: exactly T_c_cs
        return PnPEstimate(T, len(uv), len(pairs), len(inl), reproj, feat)

    def control(self, estimate: PnPEstimate) -> ControlOutput:
        if estimate.T_c_cs is None:
            self._failures.fail(f"fewer than {self.min_inliers} inliers ({estimate.reason})")
        else:
            self._failures.ok()
        calm_before = self._calm
        out = super().control(estimate.T_c_cs)  # zero twist when there is no estimate
        if (estimate.T_c_cs is not None and self._calm == 0 and self.stop_feature_px > 0
                and estimate.feature_error_px < self.stop_feature_px):
            # image-space stop test: the matched keypoints sit on their desired positions
            self._calm = calm_before + 1
            out.converged = self._calm >= self.patience
        out.info.update({"keypoints": estimate.n_keypoints, "matches": estimate.n_matches,
                         "inliers": estimate.n_inliers, "reprojection_px": estimate.reprojection_px,
                         "feature_error_px": estimate.feature_error_px, "pnp_failures": self._failures.total})
        if estimate.reason:
            out.info["reason"] = estimate.reason
        return out


# ---------------------------------------------------------------------------- photometric
@dataclass
class PhotometricEstimate:
    """Grey-level error of the current image (valid pixels of the active level) and its mean square."""

    error: np.ndarray | None
    mse: float
    n_pixels: int = 0
    L: np.ndarray | None = None  # only when the interaction matrix changes per iteration
    level: int = 0
    reason: str = ""


@dataclass
class _Level:
    """One pyramid level of the desired image: features, interaction matrix and Hessian."""

    factor: int
    sigma: float
    mask: np.ndarray
    xyZ: tuple
    I_des: np.ndarray
    grad_des: tuple
    L: np.ndarray
    H: np.ndarray
    fx: float
    fy: float


class PhotometricController(Controller):
    """Direct photometric visual servoing (Collewet & Marchand, IEEE T-RO 2011).

    Features are the grey levels of a downsampled, lightly blurred image; the interaction
    matrix is ``L_I = −(∇I_x L_x + ∇I_y L_y)`` built from the **desired** image's gradients and
    the **desired** depth (as ViSP's ``vpFeatureLuminance`` / photometric example, so ``L`` and
    ``H = LᵀL`` are computed once per episode); ``gradient="mean"`` uses the average of the
    current and desired gradients (ESM-like, recomputed each iteration). The law is
    ``v = −λ (H + μ diag H)⁻¹ Lᵀ (I − I*)``; μ starts at ``mu`` and is halved after every
    iteration whose error decreased (down to ``mu_min``), doubled when it grew (up to ``mu_max``).

    Coarse to fine: ``levels`` lists ``(downsample factor, blur σ)`` pairs, coarsest first. The
    coarse, blurred cost has the wide basin but is nearly flat along the translation/rotation
    ambiguity (at 160×120 it stalls 2–3 cm off); the controller moves to the next level when
    the error stops improving, and stops on the finest one.

    Args:
        gain: λ per iteration (fraction of the Gauss–Newton step).
        mu, mu_min, mu_max: damping schedule (restarted at ``mu`` on each level).
        levels: ``((factor, sigma), ...)``, coarsest first; factor is an integer (area average),
            sigma the Gaussian blur in pixels of that level (0 = none).
        border: pixels dropped at each border of every level.
        gradient: ``"desired"`` (default, ViSP) or ``"mean"``.
        stop_mse: on the finest level, stop when the mean squared grey-level error (levels²,
            0–255 scale) stays below it for ``stop_patience`` iterations ...
        stop_rel_change, stop_step_m, stop_step_deg: ... or its relative change stays below
            ``stop_rel_change`` while the commanded step is below these ...
        plateau_patience: ... or the error has not improved by ``stop_rel_change`` × 10 for this
            many iterations (on coarser levels: switch to the next level instead).
        stop_patience: iterations the first two tests must hold in a row.
        max_step_m, max_step_deg: saturation of the step.
        min_pixels: desired views with fewer valid pixels fail at reset.
        max_mse_growth: fail fast when the error exceeds this multiple of the level's first
            error (the photometric cost is diverging: too large a motion, a lighting change).
    """

    name = "photometric"
    needs = _NEEDS

    def __init__(self, gain: float = 0.5, mu: float = 0.01, mu_min: float = 1e-4, mu_max: float = 1.0,
                 levels=((2, 1.0), (1, 1.0)), border: int = 3, gradient: str = "desired",
                 stop_mse: float = 0.5, stop_rel_change: float = 0.01, stop_step_m: float = 0.0005,
                 stop_step_deg: float = 0.05, plateau_patience: int = 8, stop_patience: int = 3,
                 max_step_m: float = 0.05, max_step_deg: float = 5.0, min_pixels: int = 200,
                 max_mse_growth: float = 4.0):
        if not 0 < gain <= 2:
            raise VSLightningError(f"controller.gain={gain}: expected 0 < gain <= 2")
        if gradient not in ("desired", "mean"):
            raise VSLightningError(f"controller.gradient={gradient!r}: expected 'desired' or 'mean'")
        try:
            levels = [(int(f), float(sg)) for f, sg in levels]
        except (TypeError, ValueError):
            raise VSLightningError(f"controller.levels={levels!r}: expected [[factor, sigma], ...]") from None
        if not levels or any(f < 1 or sg < 0 for f, sg in levels):
            raise VSLightningError(f"controller.levels={levels!r}: expected factors >= 1 and sigmas >= 0")
        self.gain, self.mu0, self.mu_min, self.mu_max = float(gain), float(mu), float(mu_min), float(mu_max)
        self.levels, self.border, self.gradient = levels, int(border), gradient
        self.stop_mse, self.stop_rel, self.stop_step_m, self.stop_step_deg = (float(stop_mse), float(stop_rel_change),
                                                                             float(stop_step_m), float(stop_step_deg))
        self.plateau_patience, self.patience = int(plateau_patience), int(stop_patience)
        self.max_step_m, self.max_step_deg = float(max_step_m), float(max_step_deg)
        self.min_pixels, self.max_mse_growth = int(min_pixels), float(max_mse_growth)
        self._levels: list[_Level] = []
        self._lvl = 0
        self._start_level()

    def _start_level(self) -> None:
        self.mu = self.mu0
        self._prev_mse = self._mse0 = None
        self._best_mse, self._since_best = float("inf"), 0
        self._calm = 0

    @staticmethod
    def _prepare(rgb: np.ndarray, factor: int, sigma: float) -> np.ndarray:
        """Grey image, area-downsampled and blurred, float64 0–255."""
        cv2 = _cv2()
        g = _gray(rgb).astype(np.float32)
        if factor > 1:
            g = cv2.resize(g, (g.shape[1] // factor, g.shape[0] // factor), interpolation=cv2.INTER_AREA)
        if sigma > 0:
            g = cv2.GaussianBlur(g, (0, 0), sigma)
        return g.astype(np.float64)

    @staticmethod
    def _gradients(I: np.ndarray, lv: _Level):
        """∂I/∂x, ∂I/∂y w.r.t. normalised coordinates (central differences × focal) at ``lv.mask``."""
        cv2 = _cv2()
        gu = cv2.Sobel(I, cv2.CV_64F, 1, 0, ksize=3, scale=1 / 8)
        gv = cv2.Sobel(I, cv2.CV_64F, 0, 1, ksize=3, scale=1 / 8)
        return gu[lv.mask] * lv.fx, gv[lv.mask] * lv.fy

    def _build_level(self, desired: Observation, factor: int, sigma: float) -> _Level:
        cv2 = _cv2()
        K = np.asarray(desired.K, np.float64)
        I = self._prepare(desired.rgb, factor, sigma)
        h, w = I.shape
        depth = np.asarray(desired.depth, np.float32)[:h * factor, :w * factor]
        # depth of each level pixel: block mean, valid only if the whole block (and its 3×3
        # neighbourhood) has a surface without a discontinuity
        valid_full = _valid_depth_mask(depth, 0.1).astype(np.float32)
        if factor > 1:
            Z = cv2.resize(depth, (w, h), interpolation=cv2.INTER_AREA)
            valid = cv2.resize(valid_full, (w, h), interpolation=cv2.INTER_AREA) > 0.999
        else:
            Z, valid = depth, valid_full > 0
        b = self.border
        inner = np.zeros_like(valid)
        inner[b:h - b, b:w - b] = True
        mask = valid & inner & (Z > 0)
        n = int(mask.sum())
        if n < self.min_pixels:
            raise VSLightningError(f"photometric: only {n} desired pixels with depth at level 1/{factor} "
                                   f"(need >= {self.min_pixels})")
        # intrinsics of the level grid: pixel u' covers original pixels around s·u' + (s − 1)/2
        fx, fy = K[0, 0] / factor, K[1, 1] / factor
        cx, cy = (K[0, 2] - (factor - 1) / 2) / factor, (K[1, 2] - (factor - 1) / 2) / factor
        vv, uu = np.nonzero(mask)
        xyZ = ((uu - cx) / fx, (vv - cy) / fy, Z[mask].astype(np.float64))
        lv = _Level(factor, sigma, mask, xyZ, I[mask], (), np.zeros((0, 6)), np.zeros((6, 6)), fx, fy)
        lv.grad_des = self._gradients(I, lv)
        lv.L = luminance_interaction_matrix(*lv.grad_des, *xyZ)
        lv.H = lv.L.T @ lv.L
        if np.linalg.matrix_rank(lv.H, tol=1e-9 * max(np.trace(lv.H), 1e-300)) < 6:
            raise VSLightningError("photometric: the desired image has no usable gradients (textureless view)")
        return lv

    def reset(self, desired: Observation) -> None:
        _require(desired, "photometric")
        self._levels = [self._build_level(desired, f, sg) for f, sg in self.levels]
        self._lvl = 0
        self._start_level()

    def estimate(self, current: Observation) -> PhotometricEstimate:
        _require(current, "photometric", depth=False)
        lv = self._levels[self._lvl]
        I = self._prepare(current.rgb, lv.factor, lv.sigma)
        if I.shape != lv.mask.shape:
            raise VSLightningError(f"photometric: current image size {current.rgb.shape[:2]} differs from the desired")
        e = I[lv.mask] - lv.I_des
        L = None
        if self.gradient == "mean":
            gx, gy = self._gradients(I, lv)
            L = luminance_interaction_matrix(0.5 * (gx + lv.grad_des[0]), 0.5 * (gy + lv.grad_des[1]), *lv.xyZ)
        return PhotometricEstimate(e, float(np.mean(e * e)), len(e), L, self._lvl)

    def control(self, estimate: PhotometricEstimate) -> ControlOutput:
        lv = self._levels[estimate.level]
        mse = estimate.mse
        if self._mse0 is None:
            self._mse0 = max(mse, 1e-9)
        elif mse > self.max_mse_growth * self._mse0 and mse > 10 * self.stop_mse:
            raise VSLightningError(f"photometric: the error grew from {self._mse0:.1f} to {mse:.1f} "
                                   "(diverging: motion too large, lighting change or too little texture)")
        rel = float("inf")
        if self._prev_mse is not None:
            rel = abs(mse - self._prev_mse) / max(self._prev_mse, 1e-9)
            self.mu = max(self.mu * 0.5, self.mu_min) if mse < self._prev_mse else min(self.mu * 2.0, self.mu_max)
        self._prev_mse = mse
        if mse < self._best_mse * (1 - 10 * self.stop_rel):
            self._best_mse, self._since_best = mse, 0
        else:
            self._since_best += 1
        L = lv.L if estimate.L is None else estimate.L
        twist = levenberg_marquardt_twist(estimate.error, L, self.gain, self.mu)
        twist = _clip_twist(twist, self.max_step_m, self.max_step_deg)
        step_m, step_deg = float(np.linalg.norm(twist[:3])), float(np.degrees(np.linalg.norm(twist[3:])))
        small_step = step_m < self.stop_step_m and step_deg < self.stop_step_deg
        calm = mse < self.stop_mse or (rel < self.stop_rel and small_step)
        self._calm = self._calm + 1 if calm else 0
        done = self._calm >= self.patience or self._since_best >= self.plateau_patience
        info = {"valid": True, "mse": mse, "mse_rel_change": rel, "mu": self.mu, "level": estimate.level,
                "pixels": estimate.n_pixels, "step_mm": 1000 * step_m, "step_deg": step_deg}
        if done and self._lvl + 1 < len(self._levels):
            self._lvl += 1  # next (finer) level from the next iteration on
            self._start_level()
            done = False
        return ControlOutput(twist, done, info)


# ---------------------------------------------------------------------------- flow IBVS
@dataclass
class FlowEstimate:
    """Point-feature error from dense flow on a pixel grid."""

    error: np.ndarray | None  # (2N,) s − s* in normalised coordinates, [x0, y0, x1, y1, ...]
    L: np.ndarray | None  # (2N, 6)
    mean_flow_px: float = float("nan")
    n_points: int = 0
    reason: str = ""
    extra: dict = field(default_factory=dict)


class FlowIBVSController(Controller):
    """DFVS-style IBVS (Harish et al., ICRA 2020) with OpenCV dense optical flow.

    The flow ``F`` from the current to the desired image says where each current pixel ``p``
    lies in the desired one (``p* = p + F(p)``), so the point-feature error on a grid of pixels
    is ``s − s* = −F`` (in normalised coordinates). Interaction matrices use the **current**
    depth and ``K``; the law is ``v = −λ (H + μ diag H)⁻¹ Lᵀ (s − s*)``.

    Args:
        flow: ``"dis"`` (``cv2.DISOpticalFlow``, default) or ``"farneback"``.
        dis_preset: ``"ultrafast"``, ``"fast"`` or ``"medium"`` (DIS only).
        stride: grid spacing in pixels for the features.
        border: pixels dropped at each border.
        fb_check_px: drop points whose forward–backward flow disagrees by more than this
            (0 disables the backward flow).
        min_gradient: drop points whose grey-level gradient magnitude (levels/pixel, after a
            light blur) is below this (flow is unreliable there; textureless views fail).
        min_points: fewer usable points → zero twist this iteration (counted).
        max_failures: consecutive failing iterations before the episode fails fast.
        gain, mu: λ and LM damping.
        stop_flow_px, stop_patience: stop when the mean flow magnitude of the inliers (weighted
            by the robust weights) stays below this many pixels for this many iterations.
        max_step_m, max_step_deg: saturation of the step.
        robust_iterations: IRLS passes with Tukey weights (ViSP's ``vpRobust``) against wrong
            flow on repetitive texture and occlusions; 0 = plain least squares.
    """

    name = "flow_ibvs"
    needs = _NEEDS

    def __init__(self, flow: str = "dis", dis_preset: str = "medium", stride: int = 2, border: int = 4,
                 fb_check_px: float = 1.0, min_gradient: float = 1.0, min_points: int = 50, max_failures: int = 10,
                 gain: float = 0.3, mu: float = 0.01, stop_flow_px: float = 0.3, stop_patience: int = 3,
                 max_step_m: float = 0.05, max_step_deg: float = 5.0, robust_iterations: int = 3):
        flow = str(flow).lower()
        if flow not in ("dis", "farneback"):
            raise VSLightningError(f"controller.flow={flow!r}: expected 'dis' or 'farneback'")
        presets = {"ultrafast": 0, "fast": 1, "medium": 2}
        if dis_preset not in presets:
            raise VSLightningError(f"controller.dis_preset={dis_preset!r}: expected one of {list(presets)}")
        if not 0 < gain <= 1:
            raise VSLightningError(f"controller.gain={gain}: expected 0 < gain <= 1")
        self.flow_name, self.dis_preset = flow, presets[dis_preset]
        self.stride, self.border, self.fb_check_px = max(int(stride), 1), int(border), float(fb_check_px)
        self.min_gradient, self.min_points = float(min_gradient), int(min_points)
        self.gain, self.mu, self.stop_flow_px, self.patience = float(gain), float(mu), float(stop_flow_px), int(stop_patience)
        self.max_step_m, self.max_step_deg = float(max_step_m), float(max_step_deg)
        self.robust_iterations = int(robust_iterations)
        self._failures = _FailureCounter("flow_ibvs", max_failures)
        self._dis = None
        self._des_gray = None
        self._calm = 0

    def _flow(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        cv2 = _cv2()
        if self.flow_name == "dis":
            if self._dis is None:
                self._dis = cv2.DISOpticalFlow_create(self.dis_preset)
                # full-resolution patches: the presets stop at half resolution, which biases
                # sub-pixel flow towards zero and stalls the servo near the goal at 160×120
                self._dis.setFinestScale(0)
            return self._dis.calc(a, b, None)
        return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 4, 15, 5, 5, 1.1, 0)

    def reset(self, desired: Observation) -> None:
        _require(desired, "flow_ibvs")
        self._failures.reset()
        self._calm = 0
        self._des_gray = _gray(desired.rgb)
        g = self._des_gray.astype(np.float32)
        if self._textured(g).sum() < self.min_points:
            raise VSLightningError(f"flow_ibvs: fewer than {self.min_points} textured pixels on the desired "
                                   "image's grid (textureless view)")

    def _textured(self, g: np.ndarray) -> np.ndarray:
        """Grid mask of points with enough image gradient."""
        cv2 = _cv2()
        gb = cv2.GaussianBlur(g, (0, 0), 1.0)
        gu = cv2.Sobel(gb, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
        gv = cv2.Sobel(gb, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
        mag = np.hypot(gu, gv)
        # the 5×5 max: a point is usable if texture is nearby (DIS patches are 8×8)
        mag = cv2.dilate(mag, np.ones((5, 5), np.uint8))
        return self._grid(mag) >= self.min_gradient

    def _grid(self, a: np.ndarray) -> np.ndarray:
        b, s = self.border, self.stride
        return a[b:a.shape[0] - b:s, b:a.shape[1] - b:s]

    def estimate(self, current: Observation) -> FlowEstimate:
        _require(current, "flow_ibvs")
        cur = _gray(current.rgb)
        if cur.shape != self._des_gray.shape:
            raise VSLightningError(f"flow_ibvs: current image size {cur.shape} differs from the desired")
        F = self._flow(cur, self._des_gray)  # (H, W, 2): current pixel p ↦ desired pixel p + F(p)
        h, w = cur.shape
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        u, v, fu, fv = self._grid(uu), self._grid(vv), self._grid(F[..., 0]), self._grid(F[..., 1])
        Z = self._grid(np.asarray(current.depth, np.float32))
        ok = (Z > 0) & self._grid(_valid_depth_mask(current.depth, 0.05)) & self._textured(cur.astype(np.float32))
        ud, vd = u + fu, v + fv
        ok &= (ud >= 0) & (ud <= w - 1) & (vd >= 0) & (vd <= h - 1)
        if self.fb_check_px > 0:
            cv2 = _cv2()
            B = self._flow(self._des_gray, cur)
            bu = cv2.remap(B[..., 0], ud.astype(np.float32), vd.astype(np.float32), cv2.INTER_LINEAR)
            bv = cv2.remap(B[..., 1], ud.astype(np.float32), vd.astype(np.float32), cv2.INTER_LINEAR)
            ok &= np.hypot(fu + bu, fv + bv) < self.fb_check_px
        n = int(ok.sum())
        mean_flow = float(np.mean(np.hypot(fu[ok], fv[ok]))) if n else float("nan")
        if n < self.min_points:
            return FlowEstimate(None, None, mean_flow, n, reason="too few usable flow points")
        K = np.asarray(current.K, np.float64)
        x = (u[ok] - K[0, 2]) / K[0, 0]
        y = (v[ok] - K[1, 2]) / K[1, 1]
        e = -np.stack([fu[ok] / K[0, 0], fv[ok] / K[1, 1]], axis=1).reshape(-1).astype(np.float64)
        L = point_interaction_matrix(x, y, Z[ok]).reshape(-1, 6)
        return FlowEstimate(e, L, mean_flow, n, extra={"fx": K[0, 0], "fy": K[1, 1]})

    def control(self, estimate: FlowEstimate) -> ControlOutput:
        info = {"mean_flow_px": estimate.mean_flow_px, "points": estimate.n_points}
        if estimate.error is None:
            self._calm = 0
            self._failures.fail(f"fewer than {self.min_points} usable flow points")
            info.update(valid=False, flow_failures=self._failures.total, reason=estimate.reason)
            return ControlOutput(np.zeros(6), False, info)
        self._failures.ok()
        e, L = estimate.error, estimate.L
        w = np.ones(len(e) // 2)
        if self.robust_iterations > 0:
            w = _tukey_point_weights(e, L, self.mu, self.robust_iterations)
        W = np.repeat(np.sqrt(w), 2)
        twist = levenberg_marquardt_twist(W * e, W[:, None] * L, self.gain, self.mu)
        twist = _clip_twist(twist, self.max_step_m, self.max_step_deg)
        # the stop test uses the inliers' flow: consistent mismatches (repetitive texture)
        # would otherwise hold the mean above the threshold forever
        flow_px = np.hypot(e[0::2] * estimate.extra["fx"], e[1::2] * estimate.extra["fy"])
        inlier_flow = float(np.sum(w * flow_px) / max(np.sum(w), 1e-9))
        self._calm = self._calm + 1 if inlier_flow < self.stop_flow_px else 0
        info.update(valid=True, inlier_flow_px=inlier_flow, inlier_fraction=float(np.mean(w > 0.5)),
                    flow_failures=self._failures.total)
        return ControlOutput(twist, self._calm >= self.patience, info)


def _tukey_point_weights(e: np.ndarray, L: np.ndarray, mu: float, iterations: int, c: float = 4.6851) -> np.ndarray:
    """IRLS weights (Tukey biweight, MAD scale) of 2-D point features for the LS twist.

    As ViSP's ``vpRobust`` in its feature-based servo examples: each point's residual after the
    current weighted Gauss–Newton fit is ``‖e_i + L_i δ‖``; points far beyond the robust scale
    (wrong flow on repetitive texture, occlusions) get weight → 0.
    """
    n = len(e) // 2
    w = np.ones(n)
    for _ in range(iterations):
        W = np.repeat(np.sqrt(w), 2)
        delta = levenberg_marquardt_twist(W * e, W[:, None] * L, 1.0, mu)
        r = np.hypot(*(e + L @ delta).reshape(-1, 2).T)
        med = np.median(r)
        sigma = max(1.4826 * np.median(np.abs(r - med)) + med, 1e-12)  # residual norms are ≥ 0
        u = r / (c * sigma)
        w = np.where(u < 1, (1 - u * u) ** 2, 0.0)
        if w.sum() < 6:
            return np.ones(n)
    return w


CLASSICAL_CONTROLLERS = {c.name: c for c in (PnPController, PhotometricController, FlowIBVSController)}
