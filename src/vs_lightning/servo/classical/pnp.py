"""``pnp``: keypoint matches + the desired depth → PnP-RANSAC → ``T_c_cs`` → the PBVS law of ``cnn``.

The feature (:class:`KeypointPnPPose`) detects keypoints on the current image, matches them to
the desired image's keypoints, whose 3-D points come from the *desired* depth and ``K``, and
solves PnP; the task is the same PBVS task as ``cnn`` / ``oracle``
(:func:`~vs_lightning.servo.controllers.pbvs_task`) with one more stop clause: the matched
keypoints sit on their desired positions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vs_lightning.camera import backproject_pixels
from vs_lightning.errors import VSLightningError
from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_IMAGES, NEEDS_INTRINSICS, FeatureController, pbvs_task
from vs_lightning.servo.features import (Feature, Observation, gray, pose_measurement, require_inputs,
                                         valid_depth_mask)
from vs_lightning.servo.task import Measurement

__all__ = ["PnPController", "KeypointPnPPose", "DETECTORS"]

DETECTORS = ("orb", "akaze", "sift")


@dataclass(frozen=True)
class DetectorSettings:
    """Detector thresholds tuned for the benchmark's low-contrast 160×120 textures."""

    sift_contrast_threshold: float = 0.01  # OpenCV's default 0.04 finds few keypoints at 160×120
    akaze_threshold: float = 1e-4  # OpenCV's default 1e-3 likewise
    orb_levels: int = 4  # few pyramid levels: the images are small
    orb_fast_threshold: int = 5  # a low FAST threshold: fine, low-contrast textures


class KeypointPnPPose(Feature):
    """``T_c_cs`` from keypoint matches and PnP-RANSAC (see :class:`PnPController` for the arguments)."""

    def __init__(self, detector: str, n_features: int, upsample: float, ratio: float, cross_check: bool,
                 min_inliers: int, ransac_px: float, ransac_iterations: int, ransac_confidence: float,
                 max_depth_jump: float, settings: DetectorSettings = DetectorSettings()):
        self.detector_name, self.n_features, self.upsample = detector, int(n_features), float(upsample)
        self.ratio, self.cross_check, self.min_inliers = float(ratio), bool(cross_check), int(min_inliers)
        self.ransac_px, self.ransac_iterations = float(ransac_px), int(ransac_iterations)
        self.ransac_confidence, self.max_depth_jump = float(ransac_confidence), float(max_depth_jump)
        self.settings = settings
        self._detector, self._norm = self._make_detector()
        self._des_pts = self._des_uv = self._des_desc = None
        self._K = None

    def _make_detector(self):
        import cv2

        s = self.settings
        if self.detector_name == "orb":
            return cv2.ORB_create(nfeatures=self.n_features, scaleFactor=1.2, nlevels=s.orb_levels, edgeThreshold=31,
                                  patchSize=31, fastThreshold=s.orb_fast_threshold), cv2.NORM_HAMMING
        if self.detector_name == "akaze":
            return cv2.AKAZE_create(threshold=s.akaze_threshold), cv2.NORM_HAMMING
        return cv2.SIFT_create(nfeatures=self.n_features, contrastThreshold=s.sift_contrast_threshold), cv2.NORM_L2

    def _detect(self, rgb: np.ndarray):
        """Keypoints (N, 2) in original OpenCV pixels and their descriptors."""
        import cv2

        g = gray(rgb)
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

    def set_desired(self, desired: Observation) -> None:
        import cv2

        require_inputs(desired, "pnp")
        self._K = np.asarray(desired.K, np.float64)
        uv, desc = self._detect(desired.rgb)
        depth = np.asarray(desired.depth, np.float32)
        ok = np.zeros(len(uv), bool)
        if len(uv):
            valid = valid_depth_mask(depth, self.max_depth_jump)
            iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, depth.shape[1] - 1)
            iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, depth.shape[0] - 1)
            ok = valid[iv, iu]
        if ok.sum() < self.min_inliers:
            raise VSLightningError(f"pnp: only {int(ok.sum())} desired keypoints with depth "
                                   f"(need >= {self.min_inliers}); the desired view lacks texture")
        uv = uv[ok]
        Z = cv2.remap(depth, uv[:, 0].astype(np.float32)[:, None], uv[:, 1].astype(np.float32)[:, None],
                      cv2.INTER_LINEAR)[:, 0].astype(np.float64)
        self._des_pts = backproject_pixels(uv, Z, self._K)
        self._des_uv, self._des_desc = uv, desc[ok]

    def _match(self, desc: np.ndarray) -> np.ndarray:
        """(M, 2) index pairs (current, desired)."""
        import cv2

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

    def measure(self, current: Observation) -> Measurement:
        import cv2

        require_inputs(current, "pnp", depth=False)
        uv, desc = self._detect(current.rgb)

        def none(reason: str, matches: int = 0, inliers: int = 0) -> Measurement:
            return Measurement(None, reason=f"fewer than {self.min_inliers} inliers ({reason})",
                               info={"keypoints": len(uv), "matches": matches, "inliers": inliers})

        if desc is None or len(uv) < self.min_inliers:
            return none("too few keypoints")
        pairs = self._match(desc)
        if len(pairs) < self.min_inliers:
            return none("too few matches", len(pairs))
        obj = self._des_pts[pairs[:, 1]]
        img = uv[pairs[:, 0]]
        K = self._K
        try:
            ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, K, None, iterationsCount=self.ransac_iterations,
                                                     reprojectionError=self.ransac_px,
                                                     confidence=self.ransac_confidence, flags=cv2.SOLVEPNP_SQPNP)
            if not ok or inl is None or len(inl) < self.min_inliers:
                return none("too few inliers", len(pairs), 0 if inl is None else len(inl))
            inl = inl[:, 0]
            rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], K, None, rvec, tvec)
            proj, _ = cv2.projectPoints(obj[inl], rvec, tvec, K, None)
        except cv2.error as exc:  # degenerate point sets
            return none(f"PnP failed ({str(exc).strip().splitlines()[-1]})", len(pairs))
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            return none("non-finite PnP pose", len(pairs), len(inl))
        reproj = float(np.mean(np.linalg.norm(proj[:, 0] - img[inl], axis=1)))
        feat = float(np.mean(np.linalg.norm(img[inl] - self._des_uv[pairs[inl, 1]], axis=1)))
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec[:, 0]
        # PnP returns the pose of the desired-frame points in the current camera: exactly T_c_cs
        m = pose_measurement(T, keypoints=len(uv), matches=len(pairs), inliers=len(inl), reprojection_px=reproj,
                             feature_error_px=feat)
        m.sizes["feature_error_px"] = feat
        return m


class PnPController(FeatureController):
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
        ransac_iterations, ransac_confidence: RANSAC's budget and its early-exit confidence
            (OpenCV's defaults are 100 / 0.99; more iterations help with < 30 % inliers).
        max_failures: consecutive iterations without an estimate before the episode fails
            (``VSLightningError``); 0 never fails fast.
        gain, stop_translation_m, stop_rotation_deg, stop_patience, max_step_m, max_step_deg:
            the shared PBVS task and its stop test (estimated pose error small for
            ``stop_patience`` iterations), see :func:`~vs_lightning.servo.controllers.pbvs_task`.
        stop_feature_px: the stop test also holds when the mean inlier feature displacement
            (current vs desired keypoints) is below this many pixels (0 disables it).
        max_depth_jump: reject desired keypoints on depth discontinuities (relative 3×3 range:
            a keypoint on an object's silhouette has no reliable depth).
    """

    name = "pnp"
    needs = frozenset({NEEDS_IMAGES, NEEDS_INTRINSICS, NEEDS_DEPTH})

    def __init__(self, detector: str = "sift", n_features: int = 1000, upsample: float = 1.5, ratio: float = 0.8,
                 cross_check: bool = True, min_inliers: int = 8, ransac_px: float = 1.5, max_failures: int = 10,
                 gain: float = 0.3, stop_translation_m: float = 0.002, stop_rotation_deg: float = 0.2,
                 stop_patience: int = 3, max_step_m: float = 0.05, max_step_deg: float = 5.0,
                 stop_feature_px: float = 0.3, max_depth_jump: float = 0.1, ransac_iterations: int = 200,
                 ransac_confidence: float = 0.999):
        extra = ({"feature_error_px": float(stop_feature_px)},) if stop_feature_px > 0 else ()
        task = pbvs_task("pnp", gain, stop_translation_m, stop_rotation_deg, stop_patience, max_step_m, max_step_deg,
                         max_failures=max_failures, also_stop_when=extra)
        detector = str(detector).lower()
        if detector not in DETECTORS:
            raise VSLightningError(f"controller.detector={detector!r}: expected one of {list(DETECTORS)}")
        if upsample < 1:
            raise VSLightningError(f"controller.upsample={upsample}: expected >= 1")
        if min_inliers < 4:
            raise VSLightningError(f"controller.min_inliers={min_inliers}: PnP needs at least 4 points")
        feature = KeypointPnPPose(detector, n_features, upsample, ratio, cross_check, min_inliers, ransac_px,
                                  ransac_iterations, ransac_confidence, max_depth_jump)
        super().__init__(feature, task)
