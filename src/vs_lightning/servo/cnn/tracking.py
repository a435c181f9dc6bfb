"""Tracked steps: near the goal, the network on every N-th iteration only.

Near the goal the camera moves a fraction of a pixel per iteration, so the last estimate is a
start well inside the direct refinement's reach: between two network runs the step is the
refinement alone (:func:`vs_lightning.models.direct.track`), from the last estimate with the last
network run's maps. Chosen on training-family servo runs (``benchmarks/selection_probes.py``,
docs/model.md#tracked-steps-near-the-goal, docs/history.md rounds 13–15): every 5th iteration within 50 mm and 2° is as precise as every iteration and
cheaper. Far from the goal every step is the network's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["TrackingSchedule"]


@dataclass
class TrackingSchedule:
    """When a servo step is tracked; its fields are ``controller.tracking``'s settings and defaults.

    ``network_every``: the network runs every N-th iteration while the last estimate is within
    ``within_mm`` and ``within_deg`` of the goal (in both); 1: the network at every iteration."""
    network_every: int = 5
    within_mm: float = 50.0
    within_deg: float = 2.0

    def __post_init__(self) -> None:
        if self.network_every < 1:
            raise VSLightningError(f"controller.tracking.network_every={self.network_every!r}: expected a whole "
                                   "number >= 1 (1: the network at every iteration)")
        for key in ("within_mm", "within_deg"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise VSLightningError(f"controller.tracking.{key}={v!r}: expected a number > 0")
        self.reset()

    def reset(self) -> None:
        """A new episode: the next step is the network's."""
        self._since_network = 0

    def tracks(self, last_xi: np.ndarray | None) -> bool:
        """Whether this step is tracked, given the last estimate ``last_xi`` ``(6,)`` ``(t, θu)`` of
        ``T_c_cs`` (None: no estimate of this episode yet); counts the step."""
        tracked = (self.network_every > 1 and last_xi is not None and self._since_network < self.network_every - 1
                   and float(np.linalg.norm(last_xi[:3])) < float(self.within_mm) / 1000.0
                   and float(np.linalg.norm(last_xi[3:])) < math.radians(float(self.within_deg)))
        self._since_network = self._since_network + 1 if tracked else 0
        return tracked
