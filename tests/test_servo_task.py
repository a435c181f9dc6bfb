"""The servo task (servo/task.py): law, saturation, damping schedule, stop and failure counters."""
from __future__ import annotations

import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import axis_angle_to_matrix, make_transform
from vs_lightning.servo.controllers import pbvs_task
from vs_lightning.servo.features import pose_measurement
from vs_lightning.servo.task import Measurement, ServoTask, StopTest, levenberg_marquardt_twist


def test_pbvs_is_gain_times_the_pose_error_and_saturates():
    T = make_transform(axis_angle_to_matrix(np.array([0.0, 0.02, 0.0])), np.array([0.01, -0.02, 0.03]))
    m = pose_measurement(T)
    np.testing.assert_allclose(m.error, [0.01, -0.02, 0.03, 0.0, 0.02, 0.0], atol=1e-12)
    out = pbvs_task("t", gain=0.5, max_step_m=1.0, max_step_deg=90.0).step(m)
    np.testing.assert_allclose(out.twist, 0.5 * m.error, atol=1e-15)
    far = pose_measurement(make_transform(np.eye(3), np.array([0.0, 0.0, 2.0])))
    out = pbvs_task("t", gain=0.5, max_step_m=0.05).step(far)
    np.testing.assert_allclose(out.twist[:3], [0, 0, 0.05])  # direction kept, length capped


def test_stop_needs_patience_and_any_clause():
    task = ServoTask("t", 0.5, StopTest(({"a": 1.0, "b": 1.0}, {"c": 0.1}), patience=2))
    step = lambda **sizes: task.step(Measurement(np.zeros(6), None, sizes)).converged  # noqa: E731
    assert not step(a=0.5, b=2.0, c=1.0)  # no clause holds
    assert not step(a=0.5, b=0.5, c=1.0)  # first clause, once
    assert step(a=5.0, b=5.0, c=0.05)  # second clause: two in a row
    assert not step(a=5.0, b=5.0, c=5.0)


def test_missing_measurements_hold_still_and_fail_after_the_limit():
    task = ServoTask("pnp", 0.5, StopTest(({"a": 1.0},)), max_failures=3)
    for k in (1, 2):
        out = task.step(Measurement(None, reason="fewer than 8 inliers"))
        assert np.all(out.twist == 0) and not out.converged and out.info["failures"] == k
    task.step(Measurement(np.zeros(6), None, {"a": 5.0}))  # a good one resets the run, not the total
    task.step(Measurement(None, reason="fewer than 8 inliers"))
    task.step(Measurement(None, reason="fewer than 8 inliers"))
    with pytest.raises(VSLightningError, match="pnp: fewer than 8 inliers for 3 iterations in a row"):
        task.step(Measurement(None, reason="fewer than 8 inliers"))


def test_adaptive_damping_plateau_and_divergence(rng):
    L = rng.normal(size=(40, 6))
    e = rng.normal(size=40)
    task = ServoTask("photometric", 0.5, StopTest(({"mse": 0.0},), plateau_patience=2), None, None, mu=0.01,
                     adaptive_mu=(1e-4, 1.0), max_cost_growth=4.0, divergence_floor=5.0)
    out = task.step(Measurement(e, L, {"mse": 10.0}, cost=10.0))
    np.testing.assert_allclose(out.twist, levenberg_marquardt_twist(e, L, 0.5, 0.01))
    task.step(Measurement(e, L, {"mse": 8.0}, cost=8.0))  # fell → μ halved
    assert task.mu == pytest.approx(0.005)
    assert not task.step(Measurement(e, L, {"mse": 9.0}, cost=9.0)).converged  # grew → μ doubled
    assert task.mu == pytest.approx(0.01)
    assert task.step(Measurement(e, L, {"mse": 9.0}, cost=9.0)).converged  # no 10 % gain for 2 iterations
    with pytest.raises(VSLightningError, match="photometric: the error grew from 10.0 to 41.0"):
        task.step(Measurement(e, L, {"mse": 41.0}, cost=41.0))
