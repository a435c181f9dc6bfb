"""``photometric``: direct photometric visual servoing (Collewet & Marchand, IEEE T-RO 2011).

The feature (:class:`LuminancePyramid`) is the grey levels of a downsampled, lightly blurred
image; its interaction matrix ``L_I = −(∇I_x L_x + ∇I_y L_y)`` is built from the **desired**
image's gradients and the **desired** depth (as ViSP's ``vpFeatureLuminance``), coarse to fine.
The task is an LM law with an adaptive μ, a plateau and a divergence test
(:class:`~vs_lightning.servo.task.ServoTask`); when it converges on a coarse level the
controller moves to the next, finer one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vs_lightning.camera import normalize_pixels
from vs_lightning.errors import VSLightningError
from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_IMAGES, NEEDS_INTRINSICS, FeatureController
from vs_lightning.servo.features import Feature, Observation, gray, require_inputs, valid_depth_mask
from vs_lightning.servo.classical.interaction import luminance_interaction_matrix
from vs_lightning.servo.task import ControlOutput, Measurement, ServoTask, StopTest

__all__ = ["PhotometricController", "LuminancePyramid"]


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


class LuminancePyramid(Feature):
    """Grey levels ``I − I*`` of the valid pixels of the active pyramid level.

    Args:
        levels: ``((factor, sigma), ...)``, coarsest first (see :class:`PhotometricController`).
        border: pixels dropped at each border of every level.
        gradient: ``"desired"`` (``L`` fixed per level) or ``"mean"`` (ESM-like, per iteration).
        min_pixels: desired views with fewer valid pixels fail at reset.
        max_depth_jump: desired pixels on depth discontinuities (relative 3×3 range) are dropped.
    """

    def __init__(self, levels, border: int, gradient: str, min_pixels: int, max_depth_jump: float):
        self.levels, self.border, self.gradient = levels, int(border), gradient
        self.min_pixels, self.max_depth_jump = int(min_pixels), float(max_depth_jump)
        self._levels: list[_Level] = []
        self.level = 0

    @property
    def is_finest(self) -> bool:
        return self.level + 1 >= len(self._levels)

    def next_level(self) -> None:
        self.level += 1

    @staticmethod
    def _prepare(rgb: np.ndarray, factor: int, sigma: float) -> np.ndarray:
        """Grey image, area-downsampled and blurred, float64 0–255."""
        import cv2

        g = gray(rgb).astype(np.float32)
        if factor > 1:
            g = cv2.resize(g, (g.shape[1] // factor, g.shape[0] // factor), interpolation=cv2.INTER_AREA)
        if sigma > 0:
            g = cv2.GaussianBlur(g, (0, 0), sigma)
        return g.astype(np.float64)

    @staticmethod
    def _gradients(I: np.ndarray, lv: _Level):
        """∂I/∂x, ∂I/∂y w.r.t. normalised coordinates (central differences × focal) at ``lv.mask``."""
        import cv2

        gu = cv2.Sobel(I, cv2.CV_64F, 1, 0, ksize=3, scale=1 / 8)
        gv = cv2.Sobel(I, cv2.CV_64F, 0, 1, ksize=3, scale=1 / 8)
        return gu[lv.mask] * lv.fx, gv[lv.mask] * lv.fy

    def _build_level(self, desired: Observation, factor: int, sigma: float) -> _Level:
        import cv2

        K = np.asarray(desired.K, np.float64)
        I = self._prepare(desired.rgb, factor, sigma)
        h, w = I.shape
        depth = np.asarray(desired.depth, np.float32)[:h * factor, :w * factor]
        # depth of each level pixel: block mean, valid only if the whole block (and its 3×3
        # neighbourhood) has a surface without a discontinuity
        valid_full = valid_depth_mask(depth, self.max_depth_jump).astype(np.float32)
        if factor > 1:
            Z = cv2.resize(depth, (w, h), interpolation=cv2.INTER_AREA)
            valid = cv2.resize(valid_full, (w, h), interpolation=cv2.INTER_AREA) > 0.999  # every pixel of the block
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
        K_level = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        vv, uu = np.nonzero(mask)
        xy = normalize_pixels(np.stack([uu, vv], axis=-1).astype(np.float64), K_level)
        xyZ = (xy[:, 0], xy[:, 1], Z[mask].astype(np.float64))
        lv = _Level(factor, sigma, mask, xyZ, I[mask], (), np.zeros((0, 6)), np.zeros((6, 6)), fx, fy)
        lv.grad_des = self._gradients(I, lv)
        lv.L = luminance_interaction_matrix(*lv.grad_des, *xyZ)
        lv.H = lv.L.T @ lv.L
        if np.linalg.matrix_rank(lv.H, tol=1e-9 * max(np.trace(lv.H), 1e-300)) < 6:
            raise VSLightningError("photometric: the desired image has no usable gradients (textureless view)")
        return lv

    def set_desired(self, desired: Observation) -> None:
        require_inputs(desired, "photometric")
        self._levels = [self._build_level(desired, f, sg) for f, sg in self.levels]
        self.level = 0

    def measure(self, current: Observation) -> Measurement:
        require_inputs(current, "photometric", depth=False)
        lv = self._levels[self.level]
        I = self._prepare(current.rgb, lv.factor, lv.sigma)
        if I.shape != lv.mask.shape:
            raise VSLightningError(f"photometric: current image size {current.rgb.shape[:2]} differs from the desired")
        e = I[lv.mask] - lv.I_des
        L = lv.L
        if self.gradient == "mean":
            gx, gy = self._gradients(I, lv)
            L = luminance_interaction_matrix(0.5 * (gx + lv.grad_des[0]), 0.5 * (gy + lv.grad_des[1]), *lv.xyZ)
        mse = float(np.mean(e * e))
        return Measurement(e, L, {"mse": mse}, cost=mse, info={"level": self.level, "pixels": len(e)})


class PhotometricController(FeatureController):
    """Direct photometric visual servoing (Collewet & Marchand, IEEE T-RO 2011).

    The law is ``v = −λ (H + μ diag H)⁻¹ Lᵀ (I − I*)``; μ starts at ``mu`` and is halved after every
    iteration whose error decreased (down to ``mu_min``), doubled when it grew (up to ``mu_max``).
    With ``gradient="desired"`` (ViSP) ``L`` and ``H = LᵀL`` are computed once per episode;
    ``"mean"`` uses the average of the current and desired gradients (ESM-like).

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
        plateau_patience, plateau_improvement: ... or the error has not fallen by
            ``plateau_improvement`` (a fraction of its best value) for ``plateau_patience``
            iterations (on coarser levels: switch to the next level instead).
        stop_patience: iterations the first two tests must hold in a row.
        max_step_m, max_step_deg: saturation of the step.
        min_pixels: desired views with fewer valid pixels fail at reset.
        max_mse_growth, divergence_floor_mse: fail fast when the error exceeds ``max_mse_growth``
            × the level's first error and ``divergence_floor_mse`` (the photometric cost is
            diverging: too large a motion, a lighting change; near the goal a tiny error may
            double without diverging).
        max_depth_jump: desired pixels on depth discontinuities are dropped (relative 3×3 range).
    """

    name = "photometric"
    needs = frozenset({NEEDS_IMAGES, NEEDS_INTRINSICS, NEEDS_DEPTH})

    def __init__(self, gain: float = 0.5, mu: float = 0.01, mu_min: float = 1e-4, mu_max: float = 1.0,
                 levels=((2, 1.0), (1, 1.0)), border: int = 3, gradient: str = "desired",
                 stop_mse: float = 0.5, stop_rel_change: float = 0.01, stop_step_m: float = 0.0005,
                 stop_step_deg: float = 0.05, plateau_patience: int = 8, stop_patience: int = 3,
                 max_step_m: float = 0.05, max_step_deg: float = 5.0, min_pixels: int = 200,
                 max_mse_growth: float = 4.0, plateau_improvement: float = 0.1, divergence_floor_mse: float = 5.0,
                 max_depth_jump: float = 0.1):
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
        stop = StopTest(({"mse": float(stop_mse)},
                         {"cost_rel_change": float(stop_rel_change), "step_m": float(stop_step_m),
                          "step_deg": float(stop_step_deg)}),
                        patience=int(stop_patience), plateau_patience=int(plateau_patience),
                        plateau_improvement=float(plateau_improvement))
        task = ServoTask("photometric", gain, stop, float(max_step_m), float(max_step_deg), mu=mu,
                         adaptive_mu=(float(mu_min), float(mu_max)), max_cost_growth=float(max_mse_growth),
                         divergence_floor=float(divergence_floor_mse))
        super().__init__(LuminancePyramid(levels, border, gradient, min_pixels, max_depth_jump), task)

    def control(self, estimate: Measurement) -> ControlOutput:
        out = self.task.step(estimate)
        if out.converged and not self.feature.is_finest:
            self.feature.next_level()  # the finer level from the next iteration on, with a fresh task
            self.task.reset()
            out.converged = False
        return out
