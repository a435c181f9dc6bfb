"""The scale of an estimated translation, measured from the loop's own motion.

Two images fix a translation only up to the scene's scale: a network that regresses metric
``t`` takes the scale from what it learnt about how far things usually are, and on a scene it
has not seen it can be off by a factor ``s`` (``t̂ ≈ s·t``; docs/model.md round 15 measures 0.2–2.3
over the training-family servo runs, one value per run, steady along it). For PBVS that factor
is a gain: the loop moves ``λ·s`` of the way per iteration instead of ``λ``, and it stops where
``‖t̂‖`` is below the threshold, ``1/s`` of it from the goal.

What the images cannot tell, the loop's own motion can: between two iterations the camera moved
by the twist the controller commanded, ``M = exp(ξ) = (R_M, t_M)`` (metres, in the previous
camera's frame), so the desired camera seen from the new one is ``t' = R_Mᵀ (t − t_M)``. With
``t̂ = s·t`` at both iterations,

    t̂_prev − R_M t̂ = s · t_M,

one equation per step in the one unknown ``s``, whatever the estimate's direction error shared by
the two (it cancels in the difference). The step itself was commanded from ``t̂_prev``, so its
noise is in both sides: plain least squares (``Σ⟨d, t_M⟩ / Σ‖t_M‖²``) would be biased upwards by
``‖noise‖² / ‖t_M‖²``, which near the goal is most of it. :class:`MotionScale` projects instead on
the step *before* (``z``, commanded from an older estimate: an instrumental variable, uncorrelated
with ``t̂_prev``'s noise) — ``s = Σ⟨d, z⟩ / Σ⟨t_M, z⟩`` over the steps so far, older steps
forgotten by ``memory`` per iteration, steps shorter than ``min_step_mm`` left out — answers 1
until ``|Σ⟨t_M, z⟩|`` reaches ``min_evidence_mm``², and clips the result to ``bounds``.
:class:`ScaledPose` divides the feature's translation by it, so both the servo law and the stop
rule see a translation in metres of this scene.

Needs only the commanded twists (odometry of a robot that executes them: the free flyer; a
quadrotor drops the roll and pitch rates, which changes ``R_M`` by that much).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.features import Feature, Observation
from vs_lightning.servo.task import Measurement

__all__ = ["MotionScale", "ScaledPose"]


@dataclass
class MotionScale:
    """The estimated translation's scale from the commanded steps, an instrumental-variable fit
    (module docstring).

    ``enabled``: off (the default) answers 1 always. ``memory``: the weight of the previous steps'
    evidence after one more iteration (0 < memory ≤ 1; 1: never forgets). ``min_step_mm``: steps
    (and their instruments) shorter than this carry no evidence. ``min_evidence_mm``: ``√|Σ⟨t_M, z⟩|``
    (the forgotten-weighted sum of each step times the step before) needed before the scale is
    used. ``bounds``: ``(low, high)`` clip."""
    enabled: bool = False
    memory: float = 0.9
    min_step_mm: float = 0.5
    min_evidence_mm: float = 10.0
    bounds: tuple[float, float] = (0.3, 3.0)

    def __post_init__(self) -> None:
        if not 0 < float(self.memory) <= 1:
            raise ValueError(f"memory must be in (0, 1], got {self.memory}")
        if not (float(self.min_step_mm) >= 0 and float(self.min_evidence_mm) >= 0):
            raise ValueError("min_step_mm and min_evidence_mm must be >= 0")
        lo, hi = (float(b) for b in self.bounds)
        if not 0 < lo <= 1 <= hi:
            raise ValueError(f"bounds must be (low, high) with 0 < low <= 1 <= high, got {tuple(self.bounds)}")
        self.bounds = (lo, hi)
        self.reset()

    @classmethod
    def from_settings(cls, settings, where: str) -> "MotionScale":
        """The scale of a ``motion_scale`` setting (a mapping of the fields above; None: off); a bad
        key or value is one clear error naming ``where`` (e.g. ``controller.motion_scale``)."""
        fields = dict(settings or {})
        unknown = sorted(set(fields) - set(cls.__dataclass_fields__))
        if unknown:
            raise VSLightningError(f"{where}: unknown setting(s) {', '.join(unknown)}; "
                                   f"expected {', '.join(cls.__dataclass_fields__)}")
        if "bounds" in fields:
            fields["bounds"] = tuple(fields["bounds"])
        try:
            return cls(**fields)
        except (TypeError, ValueError) as exc:
            raise VSLightningError(f"{where}: {exc}") from None

    def reset(self) -> None:
        """A new episode: no evidence, scale 1."""
        self._num = self._den = 0.0
        self._previous: np.ndarray | None = None  # the last raw translation estimate (m)
        self._step: np.ndarray | None = None  # the twist commanded after it
        self._before: np.ndarray | None = None  # the translation of the step before that (the instrument)
        self.scale = 1.0

    def moved(self, twist: np.ndarray) -> None:
        """The twist ``(6,)`` ``[v, ω]`` (camera frame, per iteration) commanded after the last
        :meth:`observe`."""
        self._step = np.asarray(twist, np.float64).copy()

    def observe(self, t_hat: np.ndarray) -> float:
        """The scale after this iteration's raw translation estimate ``t_hat (3,)`` (metres, of
        ``T_c_cs`` in the current camera)."""
        t_hat = np.asarray(t_hat, np.float64)
        if not self.enabled:
            return 1.0
        if self._previous is not None and self._step is not None:
            from vs_lightning.geometry import se3_exp

            M = se3_exp(self._step)
            t_M = M[:3, 3]
            self._num *= self.memory
            self._den *= self.memory
            z = self._before
            if z is not None and 1000.0 * min(np.linalg.norm(t_M), np.linalg.norm(z)) >= self.min_step_mm:
                d = self._previous - M[:3, :3] @ t_hat
                self._num += float(d @ z)
                self._den += float(t_M @ z)
            # (an overshooting loop alternates its steps: both sums negative, their ratio still s)
            if self._den != 0 and 1000.0 * np.sqrt(abs(self._den)) >= self.min_evidence_mm:
                self.scale = float(np.clip(self._num / self._den, *self.bounds))
            self._before = t_M
        self._previous, self._step = t_hat.copy(), None
        return self.scale


class ScaledPose(Feature):
    """A PBVS pose feature whose translation is divided by :class:`MotionScale`'s scale (the
    wrapped feature's raw translation is what the scale is fitted on). The measurement's
    ``info["motion_scale"]`` is the scale used; the controller reports each commanded twist with
    :meth:`moved`."""

    def __init__(self, feature: Feature, scale: MotionScale):
        self.feature, self.motion_scale = feature, scale

    def __getattr__(self, name):  # the wrapped feature's own attributes (estimator, network_every, ...)
        if name in ("feature", "motion_scale"):
            raise AttributeError(name)
        return getattr(self.feature, name)

    def set_desired(self, desired: Observation) -> None:
        self.feature.set_desired(desired)
        self.motion_scale.reset()

    def moved(self, twist: np.ndarray) -> None:
        self.motion_scale.moved(twist)
        inner = getattr(self.feature, "moved", None)
        if inner is not None:  # e.g. NetworkPose's tracked-step prediction
            inner(twist)

    def measure(self, current: Observation) -> Measurement:
        m = self.feature.measure(current)
        if m.error is None:
            return m
        s = self.motion_scale.observe(m.error[:3])
        error = np.concatenate([m.error[:3] / s, m.error[3:]])
        sizes = dict(m.sizes, translation_m=float(np.linalg.norm(error[:3])))
        info = dict(m.info, motion_scale=s, est_translation_mm=1000.0 * sizes["translation_m"])
        return Measurement(error, m.L, sizes, m.point_px, m.cost, m.reason, info)
