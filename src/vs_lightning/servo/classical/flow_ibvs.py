"""``flow_ibvs``: DFVS-style IBVS (Harish et al., ICRA 2020) with OpenCV dense optical flow.

The feature (:class:`FlowPoints`): the flow ``F`` from the current to the desired image says
where each current pixel ``p`` lies in the desired one (``p* = p + F(p)``), so the point-feature
error on a grid of pixels is ``s − s* = −F`` (normalised coordinates), with point interaction
matrices from the **current** depth and ``K``. The task: an LM law with Tukey IRLS weights
against wrong flow, stopping when the inliers' flow is sub-pixel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vs_lightning.camera import normalize_pixels, point_interaction_matrix
from vs_lightning.errors import VSLightningError
from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_IMAGES, NEEDS_INTRINSICS, FeatureController
from vs_lightning.servo.features import Feature, Observation, gray, require_inputs, valid_depth_mask
from vs_lightning.servo.task import Measurement, ServoTask, StopTest

__all__ = ["FlowIBVSController", "FlowPoints", "FarnebackSettings", "DIS_PRESETS"]

DIS_PRESETS = {"ultrafast": 0, "fast": 1, "medium": 2}  # cv2.DISOPTICAL_FLOW_PRESET_*


@dataclass(frozen=True)
class FarnebackSettings:
    """``cv2.calcOpticalFlowFarneback``'s parameters (``flow="farneback"``)."""

    pyr_scale: float = 0.5  # each pyramid level half the previous one
    levels: int = 4  # enough for ~16 px motion at 160×120
    winsize: int = 15  # averaging window: smoother, less noisy flow than OpenCV's example value 13
    iterations: int = 5
    poly_n: int = 5  # pixel neighbourhood of the polynomial expansion (5 or 7) ...
    poly_sigma: float = 1.1  # ... and its Gaussian σ (OpenCV recommends 1.1 for poly_n=5)


class FlowPoints(Feature):
    """Point features ``s − s* = −F`` on a pixel grid (see :class:`FlowIBVSController` for the arguments)."""

    def __init__(self, flow: str, dis_preset: int, stride: int, border: int, fb_check_px: float,
                 min_gradient: float, min_points: int, max_depth_jump: float, texture_blur_sigma: float,
                 texture_window: int, farneback: FarnebackSettings = FarnebackSettings()):
        self.flow_name, self.dis_preset = flow, dis_preset
        self.stride, self.border, self.fb_check_px = max(int(stride), 1), int(border), float(fb_check_px)
        self.min_gradient, self.min_points, self.max_depth_jump = float(min_gradient), int(min_points), float(max_depth_jump)
        self.texture_blur_sigma, self.texture_window = float(texture_blur_sigma), int(texture_window)
        self.farneback = farneback
        self._dis = None
        self._des_gray = None

    def _flow(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        import cv2

        if self.flow_name == "dis":
            if self._dis is None:
                self._dis = cv2.DISOpticalFlow_create(self.dis_preset)
                # full-resolution patches: the presets stop at half resolution, which biases
                # sub-pixel flow towards zero and stalls the servo near the goal at 160×120
                self._dis.setFinestScale(0)
            return self._dis.calc(a, b, None)
        f = self.farneback
        return cv2.calcOpticalFlowFarneback(a, b, None, f.pyr_scale, f.levels, f.winsize, f.iterations, f.poly_n,
                                            f.poly_sigma, 0)

    def set_desired(self, desired: Observation) -> None:
        require_inputs(desired, "flow_ibvs")
        self._des_gray = gray(desired.rgb)
        g = self._des_gray.astype(np.float32)
        if self._textured(g).sum() < self.min_points:
            raise VSLightningError(f"flow_ibvs: fewer than {self.min_points} textured pixels on the desired "
                                   "image's grid (textureless view)")

    def _textured(self, g: np.ndarray) -> np.ndarray:
        """Grid mask of points with enough image gradient."""
        import cv2

        gb = cv2.GaussianBlur(g, (0, 0), self.texture_blur_sigma)
        gu = cv2.Sobel(gb, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
        gv = cv2.Sobel(gb, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
        mag = np.hypot(gu, gv)
        # a point is usable if texture is nearby (DIS patches are 8×8)
        mag = cv2.dilate(mag, np.ones((self.texture_window, self.texture_window), np.uint8))
        return self._grid(mag) >= self.min_gradient

    def _grid(self, a: np.ndarray) -> np.ndarray:
        b, s = self.border, self.stride
        return a[b:a.shape[0] - b:s, b:a.shape[1] - b:s]

    def measure(self, current: Observation) -> Measurement:
        import cv2

        require_inputs(current, "flow_ibvs")
        cur = gray(current.rgb)
        if cur.shape != self._des_gray.shape:
            raise VSLightningError(f"flow_ibvs: current image size {cur.shape} differs from the desired")
        F = self._flow(cur, self._des_gray)  # (H, W, 2): current pixel p ↦ desired pixel p + F(p)
        h, w = cur.shape
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        u, v, fu, fv = self._grid(uu), self._grid(vv), self._grid(F[..., 0]), self._grid(F[..., 1])
        Z = self._grid(np.asarray(current.depth, np.float32))
        ok = ((Z > 0) & self._grid(valid_depth_mask(current.depth, self.max_depth_jump))
              & self._textured(cur.astype(np.float32)))
        ud, vd = u + fu, v + fv
        ok &= (ud >= 0) & (ud <= w - 1) & (vd >= 0) & (vd <= h - 1)
        if self.fb_check_px > 0:
            B = self._flow(self._des_gray, cur)
            bu = cv2.remap(B[..., 0], ud.astype(np.float32), vd.astype(np.float32), cv2.INTER_LINEAR)
            bv = cv2.remap(B[..., 1], ud.astype(np.float32), vd.astype(np.float32), cv2.INTER_LINEAR)
            ok &= np.hypot(fu + bu, fv + bv) < self.fb_check_px
        n = int(ok.sum())
        mean_flow = float(np.mean(np.hypot(fu[ok], fv[ok]))) if n else float("nan")
        info = {"mean_flow_px": mean_flow, "points": n}
        if n < self.min_points:
            return Measurement(None, reason=f"fewer than {self.min_points} usable flow points", info=info)
        K = np.asarray(current.K, np.float64)
        x, y = normalize_pixels(np.stack([u[ok], v[ok]], axis=-1), K).T
        fx, fy = K[0, 0], K[1, 1]
        e = -np.stack([fu[ok] / fx, fv[ok] / fy], axis=1).reshape(-1).astype(np.float64)
        L = point_interaction_matrix(x, y, 1.0 / Z[ok].astype(np.float64)).reshape(-1, 6)
        # each point's flow in pixels, for the stop test (the task weights it with the IRLS weights)
        point_px = np.hypot(e[0::2] * fx, e[1::2] * fy)
        return Measurement(e, L, point_px=point_px, info=info)


class FlowIBVSController(FeatureController):
    """DFVS-style IBVS with OpenCV dense optical flow: ``v = −λ (H + μ diag H)⁻¹ Lᵀ (s − s*)``.

    Args:
        flow: ``"dis"`` (``cv2.DISOpticalFlow``, default) or ``"farneback"``.
        dis_preset: ``"ultrafast"``, ``"fast"`` or ``"medium"`` (DIS only).
        stride: grid spacing in pixels for the features.
        border: pixels dropped at each border.
        fb_check_px: drop points whose forward–backward flow disagrees by more than this
            (0 disables the backward flow).
        min_gradient: drop points whose grey-level gradient magnitude (levels/pixel, after a
            light blur) is below this (flow is unreliable there; textureless views fail).
        texture_blur_sigma, texture_window: that blur's σ (pixels) and the window (pixels) of
            the local maximum of the gradient (a point is usable when texture is nearby).
        min_points: fewer usable points → zero twist this iteration (counted).
        max_failures: consecutive failing iterations before the episode fails fast.
        gain, mu: λ and LM damping.
        stop_flow_px, stop_patience: stop when the mean flow magnitude of the inliers (weighted
            by the robust weights) stays below this many pixels for this many iterations.
        max_step_m, max_step_deg: saturation of the step.
        robust_iterations: IRLS passes with Tukey weights (ViSP's ``vpRobust``) against wrong
            flow on repetitive texture and occlusions; 0 = plain least squares.
        max_depth_jump: current pixels on depth discontinuities are dropped (relative 3×3
            range; tighter than pnp's 0.1: a flow point straddling an edge moves with either side).
    """

    name = "flow_ibvs"
    needs = frozenset({NEEDS_IMAGES, NEEDS_INTRINSICS, NEEDS_DEPTH})

    def __init__(self, flow: str = "dis", dis_preset: str = "medium", stride: int = 2, border: int = 4,
                 fb_check_px: float = 1.0, min_gradient: float = 1.0, min_points: int = 50, max_failures: int = 10,
                 gain: float = 0.3, mu: float = 0.01, stop_flow_px: float = 0.3, stop_patience: int = 3,
                 max_step_m: float = 0.05, max_step_deg: float = 5.0, robust_iterations: int = 3,
                 max_depth_jump: float = 0.05, texture_blur_sigma: float = 1.0, texture_window: int = 5):
        flow = str(flow).lower()
        if flow not in ("dis", "farneback"):
            raise VSLightningError(f"controller.flow={flow!r}: expected 'dis' or 'farneback'")
        if dis_preset not in DIS_PRESETS:
            raise VSLightningError(f"controller.dis_preset={dis_preset!r}: expected one of {list(DIS_PRESETS)}")
        if not 0 < gain <= 1:
            raise VSLightningError(f"controller.gain={gain}: expected 0 < gain <= 1")
        stop = StopTest(({"weighted_point_px": float(stop_flow_px)},), patience=int(stop_patience))
        task = ServoTask("flow_ibvs", gain, stop, float(max_step_m), float(max_step_deg), mu=float(mu),
                         robust_iterations=int(robust_iterations), max_failures=max_failures)
        feature = FlowPoints(flow, DIS_PRESETS[dis_preset], stride, border, fb_check_px, min_gradient, min_points,
                             max_depth_jump, texture_blur_sigma, texture_window)
        super().__init__(feature, task)
