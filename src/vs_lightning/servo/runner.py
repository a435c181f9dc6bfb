"""The servo loop: render → estimate → control → move, until the controller stops or 200 iterations.

Its body (estimate → control: :func:`servo_step`) is the live loop's too (``servo/live.py``).

Outcome against ground truth (docs/benchmark.md): **success** when the final translation error is below
10 % of the desired camera's distance to the scene point at its image centre and the rotation
error below 10°; **precise** when below 1 cm and 1°. Leaving the scene bounds, a non-finite
command or an exception inside the controller end the episode as failed, with its reason:
``controller error: …`` for the project's own errors (an expected outcome, e.g. too few flow
points), ``unexpected error: …`` for anything else, whose traceback is kept in
``EpisodeResult.error_traceback`` (the benchmark writes it to ``errors.log``). Nothing is printed here.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import relative_pose, rotation_angle
from vs_lightning.servo.controllers import NEEDS_DEPTH, NEEDS_GROUND_TRUTH, NEEDS_INTRINSICS, Controller
from vs_lightning.servo.features import Observation, gray
from vs_lightning.servo.task import ControlOutput

SUCCESS_FRACTION = 0.10
SUCCESS_ROT_DEG = 10.0
PRECISE_T_M = 0.01
PRECISE_ROT_DEG = 1.0


@dataclass
class EpisodeResult:
    """Per-episode outcome and per-iteration traces (traces are numpy arrays, one row per iteration)."""

    key: str
    scene: str
    controller: str
    index: int
    tier: str
    seed: int
    iterations: int
    initial_translation_mm: float
    initial_rotation_deg: float
    final_translation_mm: float
    final_rotation_deg: float
    desired_distance_m: float
    success: bool
    precise: bool
    converged: bool
    failure: str
    ms_render: float
    ms_estimate: float
    ms_control: float
    lighting: str = "same"
    final_delta: list = field(default_factory=list)  # [tx, ty, tz (mm), rx, ry, rz (deg)] of T_cs_c
    traces: dict = field(default_factory=dict)
    images: dict = field(default_factory=dict)
    error_traceback: str = ""  # the traceback of an unexpected exception (not a row column)

    def row(self) -> dict:
        """Flat dict for episodes.csv."""
        skip = {"traces", "images", "final_delta", "error_traceback"}
        out = {k: v for k, v in self.__dict__.items() if k not in skip}
        for name, v in zip(("tx_mm", "ty_mm", "tz_mm", "rx_deg", "ry_deg", "rz_deg"), self.final_delta):
            out[f"final_{name}"] = v
        return out


def pose_error(T_w_c: np.ndarray, T_w_cs: np.ndarray) -> tuple[float, float]:
    """(translation error in m, rotation error in deg) between the current and desired pose."""
    T = relative_pose(T_w_c, T_w_cs)
    return float(np.linalg.norm(T[:3, 3])), float(np.degrees(rotation_angle(T[:3, :3])))


def _delta(T_w_c, T_w_cs) -> list:
    """Current camera in the desired frame as [t (mm), extrinsic xyz Euler (deg)] (the paper's Δr)."""
    from scipy.spatial.transform import Rotation

    T = relative_pose(T_w_cs, T_w_c)
    e = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
    return [*(1000 * T[:3, 3]).tolist(), *e.tolist()]


@dataclass
class ServoStep:
    """One pass of the loop body shared by :func:`run_episode` and the live loop
    (:func:`vs_lightning.servo.live.run_live`): the controller's estimate, its command, and the
    seconds each took.

    Attributes:
        estimate: what ``controller.estimate`` returned (a :class:`~vs_lightning.servo.task.Measurement`
            for feature controllers).
        output: ``controller.control(estimate)``; ``None`` when the estimate's error was not finite
            (the task is not asked to act on it).
        twist: (6,) float64 ``[v, ω]``, camera frame, per iteration: the (saturated) command, NaN
            when there is none.
        seconds_estimate, seconds_control: wall time of the two stages.
    """

    estimate: Any
    output: ControlOutput | None
    twist: np.ndarray
    seconds_estimate: float
    seconds_control: float

    @property
    def finite(self) -> bool:
        """A usable command: a (6,) twist of finite numbers."""
        return self.output is not None and self.twist.shape == (6,) and bool(np.all(np.isfinite(self.twist)))

    @property
    def converged(self) -> bool:
        """The controller's own stop test holds."""
        return self.output is not None and bool(self.output.converged)


def servo_step(controller: Controller, current: Observation) -> ServoStep:
    """estimate → control (the task saturates the step): the loop body. Moving the robot is the
    caller's: :func:`run_episode` applies ``robot.step`` to the simulated camera, the live loop
    sends what the robot can execute (``robot.project``) to its sink. Errors propagate."""
    t1 = time.perf_counter()
    est = controller.estimate(current)
    t2 = time.perf_counter()
    error = getattr(est, "error", None)
    if error is not None and not np.all(np.isfinite(error)):
        return ServoStep(est, None, np.full(6, np.nan), t2 - t1, 0.0)
    out = controller.control(est)
    t3 = time.perf_counter()
    return ServoStep(est, out, np.asarray(out.twist, dtype=np.float64), t2 - t1, t3 - t2)


def judge_outcome(failure: str, t_err_m: float, r_err_deg: float, desired_distance_m: float) -> tuple[bool, bool, str]:
    """``(success, precise, failure)`` of an episode that ended with ``failure`` ("" when the stop
    test fired; "max iterations"; or the reason it was cut short) at the given final errors
    (docs/benchmark.md)."""
    success = (not failure.startswith(("non-finite", "left", "controller error", "unexpected error"))
               and t_err_m < SUCCESS_FRACTION * desired_distance_m and r_err_deg < SUCCESS_ROT_DEG)
    precise = success and t_err_m < PRECISE_T_M and r_err_deg < PRECISE_ROT_DEG
    if failure == "max iterations" and success:
        failure = ""  # reached the goal but the stop test never fired: not a failure of outcome
    elif failure == "max iterations":
        failure = "did not converge in max iterations"
    elif not failure and not success:
        failure = "stopped away from the goal"
    return success, precise, failure


def run_episode(renderer, info, episode, controller: Controller, robot, max_iterations: int = 200,
                record_images: bool = True, record_frames: bool = False) -> EpisodeResult:
    """Servo ``controller`` from ``episode.T_w_c0`` towards ``episode.T_w_cs`` in a built scene."""
    needs = controller.needs
    K = renderer.K

    def observe(T_w_c):
        t0 = time.perf_counter()
        rgb, depth = renderer.render(T_w_c)
        dt = time.perf_counter() - t0
        return Observation(rgb=rgb, depth=depth if NEEDS_DEPTH in needs else None,
                           K=K if NEEDS_INTRINSICS in needs else None,
                           T_w_c=T_w_c if NEEDS_GROUND_TRUTH in needs else None), dt

    from vs_lightning.servo.episodes import LIGHTING

    desired, _ = observe(episode.T_w_cs)  # always under the scene's own lights
    lighting = getattr(episode, "lighting", "same")
    if lighting != "same":
        renderer.set_lighting(**LIGHTING[lighting])
    T = episode.T_w_c0.copy()
    t0_err, r0_err = pose_error(T, episode.T_w_cs)
    traces = {k: [] for k in ("twist", "t_err_mm", "r_err_deg", "photometric", "position")}
    times = np.zeros(3)
    failure, converged, it = "", False, 0
    gray_des = gray(desired.rgb, np.float32)
    first_rgb = None
    current = None
    frames: list = []
    error_tb = ""
    try:
        controller.reset(desired)
        while it < max_iterations:
            current, t_render = observe(T)
            if first_rgb is None:
                first_rgb = current.rgb
            if record_frames:
                frames.append(current.rgb)
            e_t, e_r = pose_error(T, episode.T_w_cs)
            traces["t_err_mm"].append(1000 * e_t)
            traces["r_err_deg"].append(e_r)
            traces["photometric"].append(float(np.mean((gray(current.rgb, np.float32) - gray_des) ** 2)))
            traces["position"].append(T[:3, 3].copy())
            step = servo_step(controller, current)
            times += (t_render, step.seconds_estimate, step.seconds_control)
            it += 1
            traces["twist"].append(step.twist.copy())
            if not step.finite:
                failure = "non-finite command"
                break
            if step.converged:
                converged = True
                break
            T_prev, T = T, robot.step(T, step.twist)
            told = getattr(controller, "odometry", None)  # the robot's own measure of its motion
            if told is not None:
                told(relative_pose(T_prev, T))
            if np.any(T[:3, 3] < info.scene_min) or np.any(T[:3, 3] > info.scene_max):
                failure = "left the scene bounds"
                break
        else:
            failure = "max iterations"
    except VSLightningError as exc:  # an expected way for a method to fail (its own checks)
        failure = f"controller error: {exc}"
    except Exception as exc:  # a bug: one episode's failure must not stop the benchmark
        failure = f"unexpected error: {type(exc).__name__}: {exc}"
        error_tb = traceback.format_exc()
    final_rgb, _ = renderer.render(T)
    if lighting != "same":
        renderer.set_lighting()  # as built, for the next episode's desired view
    e_t, e_r = pose_error(T, episode.T_w_cs)
    success, precise, failure = judge_outcome(failure, e_t, e_r, episode.desired_distance)
    n = max(it, 1)
    result = EpisodeResult(
        key=episode.key, scene=episode.scene, controller=controller.name, index=episode.index, tier=episode.tier,
        seed=episode.seed, iterations=it, initial_translation_mm=1000 * t0_err, initial_rotation_deg=r0_err,
        final_translation_mm=1000 * e_t, final_rotation_deg=e_r, desired_distance_m=episode.desired_distance,
        success=bool(success), precise=bool(precise), converged=converged, failure=failure,
        ms_render=1000 * times[0] / n, ms_estimate=1000 * times[1] / n, ms_control=1000 * times[2] / n,
        lighting=lighting,
        final_delta=_delta(T, episode.T_w_cs),
        traces={k: np.asarray(v) for k, v in traces.items()}, error_traceback=error_tb,
    )
    if record_images:
        result.images = {"initial": first_rgb if first_rgb is not None else final_rgb, "desired": desired.rgb,
                         "final": final_rgb}
    if record_frames:
        result.images["frames"] = frames + [final_rgb]
    return result


def summarize(results: list, startup_s: float | None = None) -> dict:
    """Aggregate metrics over episode results (dicts from episodes.csv or EpisodeResult rows)."""
    rows = [r.row() if hasattr(r, "row") else r for r in results]
    if not rows:
        return {"episodes": 0}
    f = lambda k: np.asarray([float(r[k]) for r in rows])  # noqa: E731
    b = lambda k: np.asarray([str(r[k]).lower() in ("true", "1") for r in rows])  # noqa: E731
    out = {
        "episodes": len(rows),
        "success_rate": float(b("success").mean()),
        "precise_rate": float(b("precise").mean()),
        "median_translation_error_mm": float(np.median(f("final_translation_mm"))),
        "median_rotation_error_deg": float(np.median(f("final_rotation_deg"))),
        "mean_iterations": float(f("iterations").mean()),
        "ms_per_iteration": {
            "render": float(np.mean(f("ms_render"))),
            "estimate": float(np.mean(f("ms_estimate"))),
            "control": float(np.mean(f("ms_control"))),
        },
        "failures": {},
    }
    out["ms_per_iteration"]["total"] = float(sum(out["ms_per_iteration"].values()))
    for r in rows:
        if r["failure"]:
            out["failures"][r["failure"]] = out["failures"].get(r["failure"], 0) + 1
    if startup_s is not None:
        out["startup_s"] = float(startup_s)
    return out
