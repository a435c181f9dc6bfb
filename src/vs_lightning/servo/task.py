"""The servo task: how a measured feature error becomes a camera twist (ViSP ``vpServo`` style).

A *feature* (``servo/features.py`` and one file per method) measures the error ``e = s − s*``
and its interaction matrix ``L``; a :class:`ServoTask` owns everything that turns them into a
command, the same way for every method:

* the law — ``v = −λ (H + μ diag H)⁻¹ Lᵀ e`` with ``H = LᵀL`` (Levenberg–Marquardt; μ → 0 is
  Gauss–Newton), or PBVS's ``v = λ e`` when the feature is a pose error (``L = None``, see
  :func:`vs_lightning.servo.features.pose_measurement`);
* the damping schedule (fixed μ, or halved after an iteration whose cost fell, doubled after one
  whose cost grew);
* robust weights (Tukey biweight IRLS on 2-D point features, as ViSP's ``vpRobust``);
* saturation of the step (direction kept);
* the stop test and its counters (a clause of "quantity < bound" held for ``patience``
  iterations, or a plateau of the cost), the divergence test, and the failure counter
  (iterations in a row without a usable measurement end the episode with the reason).

Twists are ``[vx, vy, vz, wx, wy, wz]`` in the current OpenCV camera frame, per iteration.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["Measurement", "ControlOutput", "StopTest", "ServoTask", "FailureCounter", "saturate", "levenberg_marquardt_twist",
           "tukey_point_weights"]


@dataclass
class Measurement:
    """What a feature measured at one iteration.

    Attributes:
        error: (N,) ``s − s*``; ``None`` when there is no usable measurement this iteration.
        L: (N, 6) interaction matrix of the features (twist order ``[v, ω]``); ``None`` when
            ``error`` is a pose error ``(t, θu)`` of ``T_c_cs`` (PBVS: ``L ≈ −I``, ``v = λ e``).
        sizes: feature-space error magnitudes the stop test reads (e.g. ``translation_m``,
            ``rotation_deg``, ``feature_error_px``).
        point_px: (P,) per-point error magnitudes in pixels (2-D point features, two rows of
            ``error`` each): the task averages them with its robust weights into the stop
            quantity ``weighted_point_px``.
        cost: a scalar cost (e.g. the mean squared grey-level error) for the damping schedule,
            the plateau and the divergence tests; ``None`` if the feature has none.
        reason: why there is no measurement (with ``error=None``), for the failure counter.
        info: diagnostics, passed on in :class:`ControlOutput`.
    """

    error: np.ndarray | None
    L: np.ndarray | None = None
    sizes: dict[str, float] = field(default_factory=dict)
    point_px: np.ndarray | None = None
    cost: float | None = None
    reason: str = ""
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class ControlOutput:
    """One iteration's command.

    Attributes:
        twist: (6,) ``[vx, vy, vz, wx, wy, wz]`` in the current camera frame (per iteration).
        converged: the controller's own stop test holds.
        info: diagnostics (estimated errors, inlier counts, ...).
    """

    twist: np.ndarray
    converged: bool = False
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StopTest:
    """Converged when any clause holds for ``patience`` iterations in a row.

    A clause ``{"translation_m": 0.002, "rotation_deg": 0.2}`` holds when every named quantity
    is strictly below its bound. Quantities: the measurement's ``sizes``, and the task's
    ``step_m`` / ``step_deg`` (the commanded step), ``cost_rel_change`` (relative change of the
    cost since the previous iteration) and ``weighted_point_px``.

    ``plateau_patience`` > 0 also stops when the cost has not fallen by the fraction
    ``plateau_improvement`` of its best value for that many iterations.
    """

    any_of: tuple[Mapping[str, float], ...]
    patience: int = 3
    plateau_patience: int = 0
    plateau_improvement: float = 0.1

    def holds(self, quantities: Mapping[str, float]) -> bool:
        return any(all(quantities.get(k, float("nan")) < bound for k, bound in clause.items())
                   for clause in self.any_of)


class FailureCounter:
    """Counts iterations without a usable measurement; raises after ``limit`` in a row (0: never)."""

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


def saturate(twist: np.ndarray, max_step_m: float | None, max_step_deg: float | None) -> np.ndarray:
    """Scale the translation and rotation parts of a (6,) twist ``[v, ω]`` (ω in rad) down to
    ``max_step_m`` and ``max_step_deg`` (degrees), direction kept; ``None``: no limit.

    The units are the twist's: per iteration for the servo task (keeps large, wrong estimates
    from throwing the camera out of the scene), per second for the live loop's velocity limits.
    """
    v, w = twist[:3].copy(), twist[3:].copy()
    if max_step_m is not None and np.linalg.norm(v) > max_step_m:
        v *= max_step_m / np.linalg.norm(v)
    if max_step_deg is not None and np.degrees(np.linalg.norm(w)) > max_step_deg:
        w *= np.radians(max_step_deg) / np.linalg.norm(w)
    return np.concatenate([v, w])


def levenberg_marquardt_twist(error: np.ndarray, L: np.ndarray, gain: float, mu: float) -> np.ndarray:
    """LM law ``v = −λ (H + μ diag(H))⁻¹ Lᵀ e`` with ``H = LᵀL``.

    Args:
        error: (N,) feature error s − s*.
        L: (N, 6) interaction matrix of the features (camera frame).
        gain: λ.
        mu: damping (μ → 0: Gauss–Newton; large μ: gradient descent).

    Returns:
        (6,) twist ``[v, ω]``.
    """
    H = L.T @ L
    A = H + mu * np.diag(np.diag(H))
    # the tiny ridge keeps a rank-deficient H (e.g. all points on one line) solvable
    return -gain * np.linalg.solve(A + 1e-12 * np.eye(6), L.T @ error)


def tukey_point_weights(e: np.ndarray, L: np.ndarray, mu: float, iterations: int, c: float = 4.6851) -> np.ndarray:
    """IRLS weights (Tukey biweight, MAD scale) of 2-D point features for the least-squares twist.

    As ViSP's ``vpRobust`` in its feature-based servo examples: each point's residual after the
    current weighted Gauss–Newton fit is ``‖e_i + L_i δ‖``; points far beyond the robust scale
    (wrong flow on repetitive texture, occlusions) get weight → 0.

    Args:
        e: (2P,) point errors ``[x0, y0, x1, y1, ...]``; L: (2P, 6).
        mu: the damping of the fits; iterations: IRLS passes.
        c: Tukey's constant in units of the robust scale (4.6851: 95 % efficiency on Gaussian noise).

    Returns:
        (P,) weights in [0, 1] (all ones when fewer than six points would keep weight).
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


class ServoTask:
    """Gain, law, damping schedule, robust weights, saturation, stop and failure counters.

    Args:
        who: the method's name, used in error messages.
        gain: λ, the fraction of the (Gauss–Newton) step taken per iteration.
        stop: the stop test (:class:`StopTest`).
        max_step_m, max_step_deg: saturation of the step.
        mu: LM damping (ignored for pose errors).
        adaptive_mu: ``(mu_min, mu_max)``: μ restarts at ``mu`` on :meth:`reset`, is multiplied by
            ``mu_decrease`` after an iteration whose cost fell and by ``mu_increase`` after one
            whose cost did not (needs the feature's ``cost``); ``None``: μ fixed.
        robust_iterations: Tukey IRLS passes on 2-D point features (0: plain least squares).
        tukey_c: Tukey's constant (see :func:`tukey_point_weights`).
        max_failures: iterations in a row without a measurement before the episode fails (0: never).
        max_cost_growth, divergence_floor: fail when the cost exceeds ``max_cost_growth`` × its
            first value (since :meth:`reset`) *and* ``divergence_floor`` (near the goal, noise
            can double a tiny cost without anything diverging); ``None``: no divergence test.
    """

    def __init__(self, who: str, gain: float, stop: StopTest, max_step_m: float | None = 0.05,
                 max_step_deg: float | None = 5.0, mu: float = 0.01,
                 adaptive_mu: tuple[float, float] | None = None, mu_decrease: float = 0.5, mu_increase: float = 2.0,
                 robust_iterations: int = 0, tukey_c: float = 4.6851, max_failures: int = 0,
                 max_cost_growth: float | None = None, divergence_floor: float = 0.0):
        self.who, self.gain, self.stop = who, float(gain), stop
        self.max_step_m, self.max_step_deg = max_step_m, max_step_deg
        self.mu0, self.adaptive_mu = float(mu), adaptive_mu
        self.mu_decrease, self.mu_increase = float(mu_decrease), float(mu_increase)
        self.robust_iterations, self.tukey_c = int(robust_iterations), float(tukey_c)
        self.max_cost_growth, self.divergence_floor = max_cost_growth, float(divergence_floor)
        self.failures = FailureCounter(who, max_failures)
        self.reset()

    def reset(self) -> None:
        """Start over (a new episode, or a new pyramid level of the feature)."""
        self.mu = self.mu0
        self.calm = 0
        self._cost0 = self._prev_cost = None
        self._best_cost, self._since_best = float("inf"), 0
        self.failures.reset()

    def step(self, m: Measurement) -> ControlOutput:
        """One iteration: the twist and whether the stop test holds.

        Raises:
            VSLightningError: ``max_failures`` iterations in a row without a measurement, or the
                cost diverged.
        """
        info = dict(m.info)
        if m.error is None:  # nothing usable this iteration: hold still, count it
            self.calm = 0
            self.failures.fail(m.reason)
            info.update(valid=False, failures=self.failures.total, reason=m.reason)
            return ControlOutput(np.zeros(6), False, info)
        self.failures.ok()
        quantities = dict(m.sizes)
        if m.cost is not None:
            quantities["cost_rel_change"] = self._track_cost(m.cost)
        weights = None
        if m.L is None:  # a pose error in twist coordinates: PBVS
            twist = self.gain * m.error
        elif self.robust_iterations > 0:
            weights = tukey_point_weights(m.error, m.L, self.mu, self.robust_iterations, self.tukey_c)
            W = np.repeat(np.sqrt(weights), 2)
            twist = levenberg_marquardt_twist(W * m.error, W[:, None] * m.L, self.gain, self.mu)
        else:
            twist = levenberg_marquardt_twist(m.error, m.L, self.gain, self.mu)
        twist = saturate(twist, self.max_step_m, self.max_step_deg)
        quantities["step_m"] = float(np.linalg.norm(twist[:3]))
        quantities["step_deg"] = float(np.degrees(np.linalg.norm(twist[3:])))
        if m.point_px is not None:
            # the inliers' error: consistent mismatches (repetitive texture) would otherwise hold
            # the plain mean above the bound forever
            w = np.ones(len(m.point_px)) if weights is None else weights
            quantities["weighted_point_px"] = float(np.sum(w * m.point_px) / max(np.sum(w), 1e-9))
            info["inlier_fraction"] = float(np.mean(w > 0.5))
        self.calm = self.calm + 1 if self.stop.holds(quantities) else 0
        done = self.calm >= self.stop.patience
        if self.stop.plateau_patience > 0 and m.cost is not None:
            done = done or self._since_best >= self.stop.plateau_patience
        info.update(valid=True, failures=self.failures.total, mu=self.mu,
                    **{k: v for k, v in quantities.items() if k not in info})
        return ControlOutput(twist, done, info)

    def _track_cost(self, cost: float) -> float:
        """Divergence test, damping schedule and plateau counter; returns the relative change."""
        if self.max_cost_growth is not None:
            if self._cost0 is None:
                self._cost0 = max(cost, 1e-9)
            elif cost > self.max_cost_growth * self._cost0 and cost > self.divergence_floor:
                raise VSLightningError(f"{self.who}: the error grew from {self._cost0:.1f} to {cost:.1f} "
                                       "(diverging: motion too large, lighting change or too little texture)")
        rel = float("inf")
        if self._prev_cost is not None:
            rel = abs(cost - self._prev_cost) / max(self._prev_cost, 1e-9)
            if self.adaptive_mu is not None:
                mu_min, mu_max = self.adaptive_mu
                self.mu = (max(self.mu * self.mu_decrease, mu_min) if cost < self._prev_cost
                           else min(self.mu * self.mu_increase, mu_max))
        self._prev_cost = cost
        if cost < self._best_cost * (1 - self.stop.plateau_improvement):
            self._best_cost, self._since_best = cost, 0
        else:
            self._since_best += 1
        return rel
