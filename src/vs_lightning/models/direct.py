"""Direct (photometric) refinement of a rigid-pose estimate: Gauss–Newton on image intensities.

The rigid head (:mod:`vs_lightning.models.rigid`) solves the relative motion from its flow on the
1/4 grid; near the goal the flow is a fraction of a cell and its error sets the last millimetres.
This step refines that motion on the images themselves, at the network's input resolution,
with what the network predicted: its learned focal ``f``, its per-cell inverse depth ρ (upsampled)
and its confidence. Nothing else — no intrinsics, no depth, no features.

Convention (as the head's): for a pixel ``x`` of image A (normalised ``(u − c)/f``) with inverse
depth ρ, the motion ``ξ = (t, θu)`` of ``T_ab = (R(θu), t)`` (camera B in camera A's frame) moves
it to ``x' = π(Rᵀ(x̄ − ρ t))`` in image B. The residual is ``B(x') − A(x)`` on locally
contrast-normalised grey images (a change of light is not a motion), minimised with the
efficient second-order (ESM) Jacobian ``½(∇A + ∇B(x'))·∂x'/∂ξ``, Huber weights × the network's
confidence, and kept only when it lowers the robust photometric cost.

All arrays are numpy; images ``(H, W)`` float32, maps ``(h, w)``, ``xi (6,)`` float64.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vs_lightning.errors import VSLightningError


#: a Gauss–Newton step that moves the pixels by less than this on average (input pixels) ends the
#: refinement: the rest would change the estimate by less than the images can tell
STEP_TOL_PX = 0.005

def contrast_normalised_grey(chw: np.ndarray, sigma_px: float) -> np.ndarray:
    """``(3, H, W)`` network input (any affine intensity scale) → ``(H, W)`` float32 grey image
    with zero local mean and unit local contrast (Gaussian window of ``sigma_px`` pixels)."""
    g = np.ascontiguousarray(np.asarray(chw, np.float32).mean(axis=0))
    mean = cv2.GaussianBlur(g, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    d = g - mean
    var = cv2.GaussianBlur(d * d, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    # the floor keeps flat regions flat (noise is not amplified into texture): 5 % of the image's
    # mean local contrast
    std = np.sqrt(var)
    return d / np.maximum(std, 0.05 * float(std.mean()) + 1e-6)


def image_gradients(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference gradients ``(∂/∂u, ∂/∂v)`` of an ``(H, W)`` float32 image (per pixel)."""
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REFLECT)
    return gx, gy


@dataclass
class PreparedImage:
    """An image ready for alignment: contrast-normalised grey and its gradients, also stacked
    ``(H, W, 3)`` so one ``cv2.remap`` samples all three."""
    grey: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    stacked: np.ndarray

    @classmethod
    def from_input(cls, chw: np.ndarray, sigma_px: float) -> "PreparedImage":
        grey = contrast_normalised_grey(chw, sigma_px)
        gx, gy = image_gradients(grey)
        return cls(grey, gx, gy, np.ascontiguousarray(np.dstack([grey, gx, gy])))


def rotation(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-8:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1.0 - np.cos(th)) / th ** 2 * (K @ K)


@dataclass
class DirectRefiner:
    """Photometric Gauss–Newton refinement of ``ξ`` (see the module docstring); its fields are
    ``controller.photometric``'s settings and their defaults.

    ``iterations``: Gauss–Newton steps (0: off). ``sigma_px``: the contrast normalisation's window.
    ``huber``: the residual (in normalised-contrast units) above which a pixel's weight falls as
    1/|r|. ``min_gradient``: pixels whose gradient is below this fraction of the image's mean
    gradient are left out (flat areas carry no motion, only noise); of the rest, the
    ``max_pixels`` strongest are used. ``border_px``: pixels this close to the edge are left out."""
    iterations: int = 5
    sigma_px: float = 3.0
    huber: float = 0.5
    min_gradient: float = 0.5
    border_px: int = 2
    max_pixels: int = 4000

    def __post_init__(self) -> None:
        if int(self.iterations) != self.iterations or self.iterations < 0:
            raise ValueError(f"iterations must be a whole number >= 0, got {self.iterations}")
        if int(self.max_pixels) != self.max_pixels or self.max_pixels < 50:
            raise ValueError(f"max_pixels must be a whole number >= 50, got {self.max_pixels}")
        self.iterations, self.max_pixels = int(self.iterations), int(self.max_pixels)
        for name in ("sigma_px", "huber"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    @classmethod
    def from_settings(cls, settings, where: str) -> "DirectRefiner":
        """The refiner of a ``photometric`` setting (a mapping of the fields above; None: the defaults);
        a bad key or value is a clear error naming ``where`` (e.g. ``controller.photometric``)."""
        fields = dict(settings or {})
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(fields) - known)
        if unknown:
            raise VSLightningError(f"{where}: unknown setting(s) {', '.join(unknown)}; "
                                   f"expected {', '.join(sorted(known))}")
        try:
            return cls(**fields)
        except (TypeError, ValueError) as exc:
            raise VSLightningError(f"{where}: {exc}") from None

    def prepare(self, chw: np.ndarray) -> PreparedImage:
        return PreparedImage.from_input(chw, self.sigma_px)

    def refine(self, a: PreparedImage, b: PreparedImage, inv_depth: np.ndarray, confidence: np.ndarray,
               xi: np.ndarray, focal: float) -> np.ndarray:
        """``ξ (6,)`` refined on images A → B (see the module docstring); ``inv_depth`` and
        ``confidence`` ``(h, w)`` on A's map grid. Returns the input ``ξ`` when no step lowers the cost."""
        if not self.iterations:
            return xi
        ref = self.reference(a, inv_depth, confidence, focal)
        return xi if ref is None else self.refine_on(ref, b, xi)

    def reference(self, a: PreparedImage, inv_depth: np.ndarray, confidence: np.ndarray,
                  focal: float) -> "Reference | None":
        """What the refinement needs of image A and its maps, independent of B and ξ: the chosen
        pixels, their normalised coordinates, inverse depth, weights, values, gradients and
        interaction matrices (made once, it serves any number of B's). None: fewer than 50 usable
        pixels (nothing to refine on)."""
        H, W = a.grey.shape
        rho = cv2.resize(np.asarray(inv_depth, np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        conf = cv2.resize(np.asarray(confidence, np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        m = self.border_px
        ga = np.hypot(a.gx, a.gy)
        inner = np.zeros((H, W), bool)
        inner[m:H - m, m:W - m] = True
        ok = inner & (ga > self.min_gradient * float(ga[inner].mean())) & (conf > 0) & (rho > 0)
        idx = np.flatnonzero(ok)
        if idx.size < 50:
            return None
        if idx.size > self.max_pixels:  # the strongest gradients carry the motion; the rest mostly noise
            idx = idx[np.argpartition(ga.ravel()[idx], idx.size - self.max_pixels)[-self.max_pixels:]]
        v, u = np.divmod(idx, W)
        cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
        x = ((u - cx) / focal).astype(np.float32)
        y = ((v - cy) / focal).astype(np.float32)
        r_ = rho.ravel()[idx]
        w_conf = conf.ravel()[idx]
        w_conf = w_conf / max(float(w_conf.mean()), 1e-9)
        zero = np.zeros_like(r_)
        # ∂x'/∂ξ at ξ = 0 (the interaction matrix, normalised units), rows u and v: (N, 6) each
        Lu = np.stack([-r_, zero, r_ * x, x * y, -(1 + x * x), y], axis=1)
        Lv = np.stack([zero, -r_, r_ * y, 1 + y * y, -x * y, -x], axis=1)
        return Reference(xyz=np.stack([x, y, np.ones_like(x)], axis=1), inv_depth=r_, weight=w_conf,
                         value=a.grey.ravel()[idx], gx=a.gx.ravel()[idx], gy=a.gy.ravel()[idx], Lu=Lu, Lv=Lv,
                         focal=float(focal), size=(W, H))

    def refine_on(self, ref: "Reference", b: PreparedImage, xi: np.ndarray) -> np.ndarray:
        """``ξ (6,)`` refined on the reference image A (:meth:`reference`) → B; as :meth:`refine`."""
        if not self.iterations:
            return xi
        focal, (W, H) = ref.focal, ref.size
        cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
        xyz, r_, w_conf, A_val, gax, gay, Lu, Lv = (ref.xyz, ref.inv_depth, ref.weight, ref.value, ref.gx, ref.gy,
                                                      ref.Lu, ref.Lv)
        lim_u, lim_v = W - 1, H - 1

        def residuals(xi_):
            P = xyz - r_[:, None] * xi_[None, :3].astype(np.float32)
            Ps = P @ rotation(xi_[3:]).astype(np.float32)  # rows (Rᵀ p)ᵀ
            z = np.maximum(Ps[:, 2], 1e-3)
            us = Ps[:, 0] / z * focal + cx
            vs = Ps[:, 1] / z * focal + cy
            inside = (us >= 0) & (us <= lim_u) & (vs >= 0) & (vs <= lim_v)
            s = cv2.remap(b.stacked, us[None], vs[None], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
            return s[:, 0] - A_val, s[:, 1], s[:, 2], inside

        hub = np.float32(self.huber)

        def evaluate(xi_):
            """Residuals, B's sampled gradients, the in-view mask, the robust weights and the cost."""
            r, gbx, gby, inside = residuals(xi_)
            ar = np.abs(r)
            small = ar <= hub
            w = w_conf * np.where(small, 1.0, hub / np.maximum(ar, 1e-12)) * inside
            rho_h = np.where(small, 0.5 * r * r, hub * (ar - 0.5 * hub))
            n = int(inside.sum())
            return r, gbx, gby, w, float((w_conf * rho_h)[inside].sum() / max(n, 1)), n

        r, gbx, gby, w, best_cost, _ = evaluate(xi)
        best_xi = xi
        cur = np.asarray(xi, np.float64).copy()
        for _ in range(int(self.iterations)):
            gx = (0.5 * focal) * (gax + gbx)  # per normalised unit
            gy = (0.5 * focal) * (gay + gby)
            J = gx[:, None] * Lu + gy[:, None] * Lv
            Jw = J * w[:, None]
            Hm = (Jw.T @ J).astype(np.float64)
            Hm += 1e-6 * np.trace(Hm) / 6.0 * np.eye(6)
            step = np.linalg.solve(Hm, (Jw.T @ r).astype(np.float64))
            cur = cur - step
            r, gbx, gby, w, c, n_in = evaluate(cur)
            if n_in < 0.5 * len(r):  # moved out of view: not a better alignment
                break
            if c < best_cost:
                best_xi, best_cost = cur.copy(), c
            # converged: the step moved the pixels by less than STEP_TOL_PX on average
            s32 = step.astype(np.float32)
            if focal * float(np.mean(np.hypot(Lu @ s32, Lv @ s32))) < STEP_TOL_PX:
                break
        return best_xi


@dataclass
class Reference:
    """:meth:`DirectRefiner.reference`: image A's chosen pixels (N of them) and what the steps need
    of them — ``xyz (N, 3)`` normalised homogeneous coordinates, ``inv_depth``, ``weight`` (the
    confidence over its mean), ``value``, ``gx``, ``gy`` (N,) (grey and its per-pixel gradients),
    ``Lu``, ``Lv`` (N, 6) (the interaction matrix's rows), ``focal`` (pixels) and ``size`` (W, H)."""
    xyz: np.ndarray
    inv_depth: np.ndarray
    weight: np.ndarray
    value: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    Lu: np.ndarray
    Lv: np.ndarray
    focal: float
    size: tuple[int, int]


@dataclass
class TrackedMaps:
    """What a tracked servo step refines with (:func:`track`): the last network run's learned
    ``focal`` (input pixels), its maps of the current image — ``inv_depth``, ``confidence``
    ``(h, w)`` — and, from a symmetric network, of the desired image (``desired_inv_depth``,
    ``desired_confidence``), and the last estimate ``xi (6,)`` of ``T_c_cs``. Between two network
    runs near the goal the camera moves by a fraction of a pixel per iteration, so the last
    estimate is a start well inside the refinement's reach. ``reference``: the desired image's
    :class:`Reference`, made at the first tracked step after a network run and kept until the next."""
    inv_depth: np.ndarray
    confidence: np.ndarray
    focal: float
    xi: np.ndarray
    desired_inv_depth: np.ndarray | None = None
    desired_confidence: np.ndarray | None = None
    reference: Reference | None = None


def inverse_xi(xi: np.ndarray) -> np.ndarray:
    """``ξ = (t, θu) (6,)`` of ``T`` → that of ``T⁻¹ = (Rᵀ, −Rᵀt)``."""
    xi = np.asarray(xi, np.float64)
    return np.concatenate([-(rotation(xi[3:]).T @ xi[:3]), -xi[3:]])


def track(refiner: DirectRefiner, maps: TrackedMaps, current: PreparedImage, desired: PreparedImage) -> np.ndarray:
    """A tracked servo step: ``ξ (6,)`` of ``T_c_cs`` refined from ``maps.xi`` on the current and
    the desired image without the network (``maps.xi`` becomes it).

    With the desired image's maps (a symmetric network) the desired image is the reference: its
    depth belongs to the image it is used on (the current image's maps are the last network run's,
    of a view the camera has since left), and its pixels, weights and interaction matrices are made
    once per network run, not once per step; ``T_cs_c`` is refined, then inverted. Without them the
    current image is the reference, with the last run's maps."""
    if maps.desired_inv_depth is None:
        maps.xi = refiner.refine(current, desired, maps.inv_depth, maps.confidence, maps.xi, maps.focal)
        return maps.xi
    if maps.reference is None:
        maps.reference = refiner.reference(desired, maps.desired_inv_depth, maps.desired_confidence, maps.focal)
    if maps.reference is not None:
        maps.xi = inverse_xi(refiner.refine_on(maps.reference, current, inverse_xi(maps.xi)))
    return maps.xi


