"""Estimator contraction: a fast proxy for PBVS success, from single estimates (no servo loop).

PBVS with gain ``g`` commands ``g·ê`` where ``ê`` is the estimated error. If ``ê = e + δ`` the
error after one (small) step is ``(1 − g)·e − g·δ``, so ``|e'| ≤ (1 − g(1 − ρ))·|e|`` with the
*error ratio* ``ρ = |ê − e| / |e|``: the loop shrinks the error at every iteration, whatever the
gain, as long as ``ρ < 1`` at every error size it passes through. ``ρ = 0`` is the oracle and
``ρ = 1`` is an estimator that always answers "no motion".

:func:`contraction_diagnostic` measures ``ρ`` on held-out views of the five VSSD evaluation
scenes (:mod:`vs_lightning.sim.vssd`), rendered with the benchmark's camera, for displacements
of controlled size:

* pure translations of 5, 10, 20, 50, 100, 200 mm (uniform direction, no rotation): the
  translation ratio ``|t̂ − t| / |t|``, the gain along the truth ``⟨t̂, t⟩ / |t|²`` (1 = right
  size, 0 = no motion) and the spurious rotation ``|θu(R̂)|`` (degrees);
* pure rotations of 0.25, 0.5, 1, 2, 5, 10° (uniform axis, no translation): the rotation ratio
  ``|θu(R̂) − θu(R)| / |θu(R)|`` on axis-angle vectors and the spurious translation ``|t̂|`` (mm);
* one mixed displacement per view drawn like the benchmark's medium tier
  (:data:`~vs_lightning.servo.episodes.TIERS`, 10–20 cm and 5–15°): both ratios;
* the goal itself (no displacement): the estimate's size ``|t̂|`` (mm) and ``|θu(R̂)|`` (°) where
  the servo should stop. Under the desired view's own light the two images are the same render;
  under another (``lighting``) it is the offset a servo run settles at instead of the goal — the
  *false fixed point* (reported per lighting condition).

Frames (:mod:`vs_lightning.geometry`): the desired camera ``c*`` is at ``T_w_cs``; a displacement
is ``T_cs_c`` (the current camera in the desired frame, as an episode's initial offset), so the
current camera is ``T_w_c = T_w_cs @ T_cs_c`` and the truth the estimator must return is
``T_c_cs = inv(T_cs_c) = relative_pose(T_w_c, T_w_cs)``. Translations are in metres inside the
code, reported in mm; rotations in radians inside, reported in degrees.

The views use their own seed space (``SeedSequence([SEED_SPACE, seed, scene index, view])``),
disjoint from the benchmark's episode seeds (:func:`~vs_lightning.servo.episodes.make_episodes`).

Estimators: a :class:`~vs_lightning.models.estimator.RelativePoseEstimator` (the network, eager or
on ONNX Runtime; the diagnostic calls its ``predict_batch(currents, desireds) -> (N, 4, 4) T_c_cs``)
or a reference below. An estimator whose class sets ``needs_truth = True`` is also passed
``truth=`` (the (N, 4, 4) true ``T_c_cs``); only the reference :class:`OracleEstimator` does, so a
learned estimator only ever sees the two images.

The CLI is ``diagnose.py`` (conf/diagnose.yaml), which calls :func:`diagnose`.
"""
from __future__ import annotations

import csv
import json
import time
import zlib
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import axis_angle_to_matrix, make_transform, matrix_to_axis_angle, relative_pose

__all__ = ["contraction_diagnostic", "format_tables", "write_outputs", "diagnose", "make_estimator",
           "NoMotionEstimator", "OracleEstimator", "TRANSLATION_SIZES_MM", "ROTATION_SIZES_DEG", "SEED_SPACE",
           "view_rng"]

TRANSLATION_SIZES_MM = (5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
ROTATION_SIZES_DEG = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0)
MIXED_TIER = "medium"
#: first word of every view's SeedSequence: keeps these views apart from the benchmark's episodes
SEED_SPACE = 0xC0417AC7
ESTIMATORS = ("cnn", "oracle", "zero")


# ----------------------------------------------------------------------------------------------
# reference estimators


class NoMotionEstimator:
    """Always answers "the desired camera is where I am": ``T_c_cs = I`` (error ratio 1, gain 0);
    a :class:`~vs_lightning.models.estimator.RelativePoseEstimator` that ignores its images."""

    name = "zero"
    needs_truth = False
    image_size = (0, 0)  # any: the images are not read

    def set_desired(self, desired_rgb: np.ndarray) -> None:
        pass

    def predict_pose(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def predict(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        return np.eye(4)

    def predict_pose_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        return np.tile(self.predict_pose(None), (len(currents), 1))

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 4, 4) float64 identities for N image pairs."""
        return np.tile(np.eye(4), (len(currents), 1, 1))


class OracleEstimator:
    """Returns the true ``T_c_cs`` it is handed (error ratio 0): the upper bound of any estimator.

    It declares ``needs_truth = True``, so :func:`contraction_diagnostic` passes ``truth``;
    it ignores the images.
    """

    name = "oracle"
    needs_truth = True

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray], *,
                      truth: np.ndarray) -> np.ndarray:
        """(N, 4, 4) float64 copy of ``truth`` (the true ``T_c_cs`` of each pair)."""
        truth = np.asarray(truth, dtype=np.float64)
        if truth.shape != (len(currents), 4, 4):
            raise VSLightningError(f"oracle: truth of shape {truth.shape} for {len(currents)} image pairs")
        return truth.copy()


def check_settings(scenes, views_per_scene, seed, camera_width, camera_height) -> None:
    """The diagnostic's settings, checked before the estimator loads or a scene is built."""
    from vs_lightning.sim.vssd import BUILDERS

    def whole(value) -> int | None:  # int() would truncate 2.5 and fail on text with a traceback
        try:
            return int(value) if not isinstance(value, bool) and float(value) == int(value) else None
        except (TypeError, ValueError):
            return None

    bad = [s for s in scenes if s not in BUILDERS]
    if bad or not scenes:
        raise VSLightningError(f"scenes={scenes}: expected some of the held-out scenes {list(BUILDERS)}")
    if (whole(views_per_scene) or 0) < 1:
        raise VSLightningError(f"views_per_scene={views_per_scene}: expected a positive number of views per scene")
    if whole(seed) is None or whole(seed) < 0:
        raise VSLightningError(f"seed={seed}: expected a non-negative integer")
    if (whole(camera_width) or 0) < 8 or (whole(camera_height) or 0) < 8:
        raise VSLightningError(f"camera {camera_width}x{camera_height}: expected at least 8x8 pixels")


def make_estimator(kind: str, ckpt: str | None = None, device: str = "cpu", backend: str = "torch",
                   photometric: dict | None = None, keyframe_mm: float = 0.0, keyframe_settings: dict | None = None):
    """``"cnn"`` (the network of ``ckpt`` on ``backend`` — ``torch``: the eager
    :class:`~vs_lightning.models.estimator.PoseEstimator` on ``device``, one batch per view; ``onnx``
    or ``onnx_int8``: the servo loop's graphs — as a
    :class:`~vs_lightning.models.estimator.RelativePoseEstimator`), ``"oracle"``
    (:class:`OracleEstimator`) or ``"zero"`` (:class:`NoMotionEstimator`).
    ``photometric``: the direct refinement (``controller.photometric``'s fields; ``iterations`` 0:
    the network's own estimate). ``keyframe_mm`` > 0: the loop's keyframe depth too, its keyframes
    this far away, with any other ``controller.keyframe_depth`` field from ``keyframe_settings``.
    With either, each pair is estimated by the servo loop's own pipeline
    (:class:`~vs_lightning.servo.cnn.controller.CNNPose`, as its first step: :class:`PipelinePairs`)."""
    if kind == "zero":
        return NoMotionEstimator()
    if kind == "oracle":
        return OracleEstimator()
    if kind != "cnn":
        raise VSLightningError(f"estimator={kind!r}: expected one of {list(ESTIMATORS)}")
    if str(ckpt) != "shipped" and (not ckpt or not Path(str(ckpt)).expanduser().is_file()):
        raise VSLightningError(
            f"ckpt={ckpt!r}: checkpoint not found. Train one with `python train.py` (or `dvc repro train`; "
            "the pipeline writes outputs/train/checkpoints/best.ckpt), or pass ckpt=PATH or ckpt=shipped "
            "(estimator=oracle or estimator=zero need none)")
    from vs_lightning.models.direct import DirectRefiner
    from vs_lightning.models.release import resolve_checkpoint
    from vs_lightning.servo.cnn.network import load_network

    refiner = DirectRefiner.from_settings(photometric, "photometric")
    path, _ = resolve_checkpoint(str(ckpt), announce=False)
    network = load_network(path, backend, device, threads=1)
    if not refiner.iterations and not keyframe_mm > 0:
        return network
    if not network.split:
        raise VSLightningError(f"photometric.iterations / keyframe_mm: {ckpt} is not a rigid-flow network (the "
                               "refinement and keyframe depth need its maps: model=flownetc_rigid)")
    keyframes = None
    if keyframe_mm > 0:
        import dataclasses

        from vs_lightning.servo.cnn.keyframes import KeyframeDepth

        fields = {**dict(keyframe_settings or {}), "enabled": True, "baseline_mm": float(keyframe_mm)}
        unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(KeyframeDepth)})
        if unknown:
            raise VSLightningError(f"keyframe_depth: unknown setting(s) {', '.join(unknown)}; expected "
                                   f"{', '.join(f.name for f in dataclasses.fields(KeyframeDepth))}")
        keyframes = KeyframeDepth(**fields)
    return PipelinePairs(network, refiner, keyframes)


class PipelinePairs:
    """The servo loop's estimator, one pair at a time (:meth:`CNNPose.estimate_pair
    <vs_lightning.servo.cnn.controller.CNNPose.estimate_pair>`: its first step, no tracked steps),
    with the keyframe depth when ``keyframes`` is given. ``predict_batch(currents, desireds,
    keyframes=)``: ``keyframes[i]`` is ``(rgb, T_c_k)`` — a uint8 (H, W, 3) image of pair ``i``'s
    scene from a camera at ``T_c_k`` (4, 4) in the current camera's frame — or None."""

    def __init__(self, network, refiner, keyframes=None):
        from vs_lightning.servo.cnn.controller import CNNPose
        from vs_lightning.servo.cnn.tracking import TrackingSchedule

        self.pipeline = CNNPose(network, refiner, TrackingSchedule(network_every=1), keyframes)
        self.keyframes, self.image_size = keyframes, network.image_size
        #: pairs given a keyframe, and of them those whose depth it rescaled (the rest: flat images)
        self.with_keyframe, self.rescaled = 0, 0

    def predict_batch(self, currents, desireds, keyframes=None) -> np.ndarray:
        """``(N, 4, 4)`` float64 ``T_c_cs`` of N pairs (see the class docstring)."""
        keyframes = [None] * len(currents) if keyframes is None else keyframes
        if not len(currents) == len(desireds) == len(keyframes):
            raise VSLightningError(f"predict_batch: {len(currents)} current images, {len(desireds)} desired images "
                                   f"and {len(keyframes)} keyframes")
        out = []
        for c, d, k in zip(currents, desireds, keyframes):
            out.append(self.pipeline.estimate_pair(c, d, k))
            if k is not None and self.keyframes is not None:
                self.with_keyframe += 1
                self.rescaled += self.keyframes.rescaled
        return np.stack(out) if out else np.zeros((0, 4, 4))


# ----------------------------------------------------------------------------------------------
# the diagnostic


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def view_rng(seed: int, scene: str, view: int) -> np.random.Generator:
    """The random stream of the diagnostic's ``view`` of ``scene`` (its desired pose, then its
    displacements): ``SeedSequence([SEED_SPACE, seed, scene id, view])``, the scene id its index
    in :data:`vs_lightning.sim.vssd.SCENES` (a stable hash of the name for other scenes)."""
    from vs_lightning.sim.vssd import SCENES

    scene_id = SCENES.index(scene) if scene in SCENES else zlib.crc32(scene.encode())
    return np.random.default_rng(np.random.SeedSequence([SEED_SPACE, int(seed), scene_id, int(view)]))


def _valid_position(info, p: np.ndarray) -> bool:
    """The same test :func:`~vs_lightning.servo.episodes.make_episodes` applies to initial cameras."""
    return bool(np.all(p > info.scene_min) and np.all(p < info.scene_max) and not info.inside_obstacle(p[None])[0])


def _displacements(info, rng: np.random.Generator, T_w_cs: np.ndarray) -> list[tuple[str, float, np.ndarray]]:
    """The view's displacements ``(kind, size, T_cs_c)``: pure translations (size in mm), pure
    rotations (size in degrees), one mixed medium-tier one (size = its translation in mm), then
    the goal (size 0: no displacement).

    A translated camera that would leave the scene or enter an obstacle draws a new direction
    (up to 100 tries, as the benchmark does for its initial cameras)."""
    from vs_lightning.servo.episodes import TIERS, random_displacement

    out = []
    for s_mm in TRANSLATION_SIZES_MM:
        for _ in range(100):
            D = make_transform(np.eye(3), _unit(rng) * s_mm / 1000.0)
            if _valid_position(info, (T_w_cs @ D)[:3, 3]):
                break
        out.append(("translation", s_mm, D))
    for s_deg in ROTATION_SIZES_DEG:
        out.append(("rotation", s_deg, make_transform(axis_angle_to_matrix(_unit(rng) * np.radians(s_deg)), np.zeros(3))))
    t_range, r_range = TIERS[MIXED_TIER]
    t_scale = float(info.meta.get("tier_scale", 1.0))
    for _ in range(100):
        D = random_displacement(rng, t_range, r_range, t_scale)
        if _valid_position(info, (T_w_cs @ D)[:3, 3]):
            break
    out.append(("mixed", 1000.0 * float(np.linalg.norm(D[:3, 3])), D))
    out.append(("goal", 0.0, np.eye(4)))  # draws nothing: the other displacements are as before
    return out


def _sample_metrics(T_true: np.ndarray, T_est: np.ndarray) -> dict[str, float]:
    """Per-pair metrics of an estimate ``T_est`` of the true ``T_c_cs`` ``T_true`` (both (4, 4)).

    Ratios whose truth is zero (the translation ratio of a pure rotation, the rotation ratio of
    a pure translation) are NaN; the spurious motion measures the estimate instead."""
    t, t_hat = T_true[:3, 3], T_est[:3, 3]
    w, w_hat = matrix_to_axis_angle(T_true[:3, :3]), matrix_to_axis_angle(T_est[:3, :3])
    nt, nw = float(np.linalg.norm(t)), float(np.linalg.norm(w))
    nan = float("nan")
    return {
        "true_translation_mm": 1000.0 * nt,
        "true_rotation_deg": float(np.degrees(nw)),
        "translation_ratio": float(np.linalg.norm(t_hat - t)) / nt if nt > 0 else nan,
        "translation_gain": float(t_hat @ t) / nt**2 if nt > 0 else nan,
        "rotation_ratio": float(np.linalg.norm(w_hat - w)) / nw if nw > 0 else nan,
        "rotation_gain": float(w_hat @ w) / nw**2 if nw > 0 else nan,
        "estimated_translation_mm": 1000.0 * float(np.linalg.norm(t_hat)),
        "estimated_rotation_deg": float(np.degrees(np.linalg.norm(w_hat))),
    }


def _stat(values, q: float | None = None) -> float | None:
    """Median (``q=None``) or ``q``-th percentile; None for no samples or non-finite values."""
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 0 or not np.all(np.isfinite(v)):
        return None
    return float(np.median(v) if q is None else np.percentile(v, q))


def _size_key(size: float, unit: str) -> str:
    return f"{size:g}{unit}"


def _aggregate(samples: list[dict]) -> dict[str, Any]:
    """Statistics per size over ``samples`` (see :func:`contraction_diagnostic`'s return value)."""
    out: dict[str, Any] = {"translation": {}, "rotation": {}}
    for s in TRANSLATION_SIZES_MM:
        m = [x for x in samples if x["kind"] == "translation" and x["size"] == s]
        out["translation"][_size_key(s, "mm")] = {
            "size_mm": s, "n": len(m),
            "ratio_median": _stat(x["translation_ratio"] for x in m),
            "ratio_p90": _stat((x["translation_ratio"] for x in m), 90),
            "gain_median": _stat(x["translation_gain"] for x in m),
            "spurious_rotation_deg_median": _stat(x["estimated_rotation_deg"] for x in m),
        }
    for s in ROTATION_SIZES_DEG:
        m = [x for x in samples if x["kind"] == "rotation" and x["size"] == s]
        out["rotation"][_size_key(s, "deg")] = {
            "size_deg": s, "n": len(m),
            "ratio_median": _stat(x["rotation_ratio"] for x in m),
            "ratio_p90": _stat((x["rotation_ratio"] for x in m), 90),
            "gain_median": _stat(x["rotation_gain"] for x in m),
            "spurious_translation_mm_median": _stat(x["estimated_translation_mm"] for x in m),
        }
    m = [x for x in samples if x["kind"] == "mixed"]
    out["mixed"] = {
        "tier": MIXED_TIER, "n": len(m),
        "translation_mm_median": _stat(x["true_translation_mm"] for x in m),
        "rotation_deg_median": _stat(x["true_rotation_deg"] for x in m),
        "translation_ratio_median": _stat(x["translation_ratio"] for x in m),
        "translation_ratio_p90": _stat((x["translation_ratio"] for x in m), 90),
        "rotation_ratio_median": _stat(x["rotation_ratio"] for x in m),
        "rotation_ratio_p90": _stat((x["rotation_ratio"] for x in m), 90),
        "translation_gain_median": _stat(x["translation_gain"] for x in m),
        "rotation_gain_median": _stat(x["rotation_gain"] for x in m),
    }
    goal = [x for x in samples if x["kind"] == "goal"]
    out["goal"] = _goal_stats(goal)
    lights = sorted({x["lighting"] for x in goal})
    if len(lights) > 1:
        out["goal"]["per_lighting"] = {k: _goal_stats([x for x in goal if x["lighting"] == k]) for k in lights}
    return out


def _goal_stats(m: list[dict]) -> dict[str, Any]:
    """The estimate's size at the goal (no displacement): median and p90 of ``|t̂|`` and ``|θu(R̂)|``."""
    return {"n": len(m),
            "translation_mm_median": _stat(x["estimated_translation_mm"] for x in m),
            "translation_mm_p90": _stat((x["estimated_translation_mm"] for x in m), 90),
            "rotation_deg_median": _stat(x["estimated_rotation_deg"] for x in m),
            "rotation_deg_p90": _stat((x["estimated_rotation_deg"] for x in m), 90)}


def _summary(agg: dict) -> dict[str, Any]:
    """Worst p90 ratio over the sizes; ``contracts_p90``: every p90 ratio (mixed included) < 1."""
    tp = [v["ratio_p90"] for v in agg["translation"].values()] + [agg["mixed"]["translation_ratio_p90"]]
    rp = [v["ratio_p90"] for v in agg["rotation"].values()] + [agg["mixed"]["rotation_ratio_p90"]]
    worst = lambda xs: None if any(x is None for x in xs) else max(xs)  # noqa: E731
    wt, wr = worst(tp), worst(rp)
    return {"max_translation_ratio_p90": wt, "max_rotation_ratio_p90": wr,
            "contracts_p90": bool(wt is not None and wr is not None and wt < 1 and wr < 1)}


def contraction_diagnostic(estimator, scenes: Sequence[str] = ("house", "kitchen", "outdoor", "office", "objects"),
                           views_per_scene: int = 6, seed: int = 1, camera_width: int = 160,
                           camera_height: int = 120, progress: bool = True, *, camera_fovy_deg: float = 60.0,
                           name: str | None = None, lighting: str = "same", keyframe_mm: float = 0.0
                           ) -> dict[str, Any]:
    """Error ratios of ``estimator`` per displacement size on held-out VSSD views.

    Args:
        estimator: a :class:`~vs_lightning.models.estimator.RelativePoseEstimator` or a reference
            estimator; its ``predict_batch(currents, desireds) -> (N, 4, 4)`` float ``T_c_cs``, where
            ``currents``/``desireds`` are lists of uint8 (H, W, 3) RGB images (``camera_height`` ×
            ``camera_width``); it is called once per view with that view's 14 pairs. If it sets
            ``needs_truth = True`` it is called with ``truth=`` (N, 4, 4) true ``T_c_cs`` as well.
        scenes: VSSD scene names (:data:`vs_lightning.sim.vssd.SCENES`); each is built once, with
            one renderer for all its views (the same camera and scene builder as ``evaluate.py``).
        views_per_scene: desired views per scene, drawn with
            :func:`~vs_lightning.servo.episodes.sample_desired` from
            :func:`view_rng` (``SeedSequence([SEED_SPACE, seed, SCENES.index(scene), view])``;
            so a subset of the scenes gets the same views as the full run).
        seed: non-negative integer.
        camera_width, camera_height, camera_fovy_deg: the rendered pinhole camera (pixels, degrees).
        progress: a tqdm bar over the views.
        name: the estimator's name in the result (default: its ``name`` attribute or class name).
        lighting: the current views' lighting relative to the desired view's, as the benchmark's
            ``episode.lighting`` (:data:`~vs_lightning.servo.episodes.LIGHTING`): ``same``, ``dim``,
            ``bright``, ``moved``, ``tinted``, or ``mixed`` (view ``v`` of every scene gets
            ``MIXED[v % 4]``). The desired view is always rendered under the scene's own lights.
        keyframe_mm: > 0: every translated, mixed and goal pair also gets a *keyframe* — the scene
            seen from ``keyframe_mm`` away from the current camera in a random direction (its own
            seed, independent of the goal's; under the current view's light) — handed to the
            estimator's ``predict_batch(..., keyframes=[(rgb, T_c_k) or None])`` with its pose in
            the current camera's frame: what the servo loop knows of a frame it kept by its
            odometry (:mod:`vs_lightning.servo.cnn.keyframes`). Pure rotations get none (a loop
            turning in place has no baseline). 0: single pairs.

    Returns:
        A JSON-ready dict: ``translation`` keyed ``"5mm"`` … ``"200mm"`` (``ratio_median``,
        ``ratio_p90``, ``gain_median``, ``spurious_rotation_deg_median``, ``n``), ``rotation``
        keyed ``"0.25deg"`` … ``"10deg"`` (``ratio_median``, ``ratio_p90``, ``gain_median``,
        ``spurious_translation_mm_median``, ``n``), ``mixed`` (both ratios' median/p90 and gains,
        the median true sizes), ``goal`` (``translation_mm_median``/``_p90``,
        ``rotation_deg_median``/``_p90`` of the estimate at no displacement, ``n``; with more than
        one lighting condition also ``per_lighting``: the same per condition), ``per_scene`` (the
        same per scene), ``summary`` (worst p90
        ratios, ``contracts_p90``), ``meta`` (settings, timings in seconds) and ``samples`` (one
        dict per image pair: scene, view, kind, size, true/estimated sizes, ratios, gains).
        Statistics are None where a value is not finite.
    """
    from tqdm import tqdm

    from vs_lightning.servo.episodes import LIGHTING, TIERS, episode_lighting, sample_desired
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    scenes = [str(s) for s in scenes]
    check_settings(scenes, views_per_scene, seed, camera_width, camera_height)
    views_per_scene, seed = int(views_per_scene), int(seed)
    lighting = str(lighting)
    episode_lighting(lighting, 0)  # validate before building anything
    needs_truth = bool(getattr(estimator, "needs_truth", False))
    name = name or getattr(estimator, "name", None) or type(estimator).__name__
    cam = SimpleNamespace(width=int(camera_width), height=int(camera_height), fovy_deg=float(camera_fovy_deg))

    t_start = time.perf_counter()
    secs = {"build": 0.0, "sample_views": 0.0, "render": 0.0, "estimate": 0.0}
    samples: list[dict] = []
    n_pairs = 0
    bar = tqdm(total=len(scenes) * views_per_scene, desc="contraction views", unit="view", disable=not progress)
    for scene in scenes:
        t0 = time.perf_counter()
        renderer, info = build_scene(builtin_kind(scene), scene, cam)  # one renderer per scene
        secs["build"] += time.perf_counter() - t0
        for view in range(views_per_scene):
            rng = view_rng(seed, scene, view)
            t0 = time.perf_counter()
            T_w_cs, _ = sample_desired(info, renderer, rng)
            secs["sample_views"] += time.perf_counter() - t0
            disp = _displacements(info, rng, T_w_cs)
            t0 = time.perf_counter()
            desired, _ = renderer.render(T_w_cs)  # under the scene's own lights, as the benchmark's
            light = episode_lighting(lighting, view)
            if light != "same":
                renderer.set_lighting(**LIGHTING[light])
            currents, truth, keyframes = [], [], []
            kf_rng = np.random.default_rng([SEED_SPACE, seed, zlib.crc32(scene.encode()), view, 1])
            for kind, _, D in disp:
                T_w_c = T_w_cs @ D
                currents.append(renderer.render(T_w_c)[0])
                truth.append(relative_pose(T_w_c, T_w_cs))  # = inv(D): the label of the pair
                if keyframe_mm > 0 and kind != "rotation":
                    T_c_k = make_transform(np.eye(3), _unit(kf_rng) * keyframe_mm / 1000.0)
                    keyframes.append((renderer.render(T_w_c @ T_c_k)[0], T_c_k))
                else:
                    keyframes.append(None)
            if light != "same":
                renderer.set_lighting()  # back to the scene's own lights for the next desired view
            secs["render"] += time.perf_counter() - t0
            truth = np.stack(truth)
            desireds = [desired] * len(currents)
            t0 = time.perf_counter()
            if needs_truth:
                est = estimator.predict_batch(currents, desireds, truth=truth.copy())
            elif keyframe_mm > 0:
                est = estimator.predict_batch(currents, desireds, keyframes=keyframes)
            else:
                est = estimator.predict_batch(currents, desireds)
            secs["estimate"] += time.perf_counter() - t0
            est = np.asarray(est, dtype=np.float64)
            if est.shape != truth.shape:
                raise VSLightningError(f"estimator {name!r}: predict_batch returned shape {est.shape} for "
                                       f"{len(currents)} pairs; expected ({len(currents)}, 4, 4) T_c_cs")
            n_pairs += len(currents)
            for (kind, size, _), Tt, Te in zip(disp, truth, est):
                samples.append({"scene": scene, "view": view, "lighting": light, "kind": kind, "size": size,
                                **_sample_metrics(Tt, Te)})
            bar.set_postfix_str(scene)
            bar.update()
        del renderer, info
    bar.close()

    result = {"estimator": name, **_aggregate(samples)}
    result["per_scene"] = {s: _aggregate([x for x in samples if x["scene"] == s]) for s in scenes}
    result["summary"] = _summary(result)
    total = time.perf_counter() - t_start
    t_range, r_range = TIERS[MIXED_TIER]
    result["meta"] = {
        "estimator": name, "scenes": scenes, "views_per_scene": views_per_scene, "seed": seed, "lighting": lighting,
        "keyframe_mm": float(keyframe_mm),
        **({"keyframe_pairs": int(estimator.with_keyframe), "keyframe_pairs_rescaled": int(estimator.rescaled)}
           if hasattr(estimator, "with_keyframe") else {}),
        "seed_space": SEED_SPACE, "camera": {"width": cam.width, "height": cam.height, "fovy_deg": cam.fovy_deg},
        "translation_sizes_mm": list(TRANSLATION_SIZES_MM), "rotation_sizes_deg": list(ROTATION_SIZES_DEG),
        "mixed": {"tier": MIXED_TIER, "translation_m": list(t_range), "rotation_deg": list(r_range)},
        "pairs": n_pairs,
        "seconds": {"total": total, **secs},
        "ms_per_estimate": 1000.0 * secs["estimate"] / max(n_pairs, 1),
    }
    result["samples"] = samples
    return result


# ----------------------------------------------------------------------------------------------
# outputs


def _fmt(x, spec: str) -> str:
    return "–" if x is None else format(x, spec)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def format_tables(result: dict) -> str:
    """Markdown: a legend line, the pure-translation table, the pure-rotation table, the mixed
    table, the goal table (the estimate at no displacement) and the per-scene table of median
    error ratios."""
    tr, ro, mx, meta = result["translation"], result["rotation"], result["mixed"], result["meta"]
    cam = meta["camera"]
    lines = [f"Estimator **{result['estimator']}**: {len(meta['scenes'])} scenes × {meta['views_per_scene']} views, "
             f"seed {meta['seed']}, camera {cam['width']}×{cam['height']}"
             + (f", current views lit {meta['lighting']}" if meta.get("lighting", "same") != "same" else "")
             + ". Error ratio 0 = oracle, "
             "1 = no motion; PBVS shrinks the error at a size when the ratio is < 1.", ""]
    lines += _md_table(["pure translation", *(f"{v['size_mm']:g} mm" for v in tr.values())], [
        ["translation error ratio (median)", *(_fmt(v["ratio_median"], ".3f") for v in tr.values())],
        ["p90", *(_fmt(v["ratio_p90"], ".3f") for v in tr.values())],
        ["gain ⟨t̂,t⟩/‖t‖² (median)", *(_fmt(v["gain_median"], ".3f") for v in tr.values())],
        ["spurious rotation (°)", *(_fmt(v["spurious_rotation_deg_median"], ".2f") for v in tr.values())],
    ])
    lines.append("")
    lines += _md_table(["pure rotation", *(f"{v['size_deg']:g}°" for v in ro.values())], [
        ["rotation error ratio (median)", *(_fmt(v["ratio_median"], ".3f") for v in ro.values())],
        ["p90", *(_fmt(v["ratio_p90"], ".3f") for v in ro.values())],
        ["spurious translation (mm)", *(_fmt(v["spurious_translation_mm_median"], ".1f") for v in ro.values())],
    ])
    lines.append("")
    lo_t, hi_t = (100 * x for x in meta["mixed"]["translation_m"])
    lo_r, hi_r = meta["mixed"]["rotation_deg"]
    lines += _md_table([f"mixed ({mx['tier']} tier: {lo_t:g}–{hi_t:g} cm, {lo_r:g}–{hi_r:g}°; n={mx['n']})",
                        "median", "p90", "gain (median)"], [
        ["translation error ratio", _fmt(mx["translation_ratio_median"], ".3f"),
         _fmt(mx["translation_ratio_p90"], ".3f"), _fmt(mx["translation_gain_median"], ".3f")],
        ["rotation error ratio", _fmt(mx["rotation_ratio_median"], ".3f"),
         _fmt(mx["rotation_ratio_p90"], ".3f"), _fmt(mx["rotation_gain_median"], ".3f")],
    ])
    lines.append("")
    goal = result.get("goal")
    if goal and goal["n"]:
        lit = meta.get("lighting", "same")
        per = goal.get("per_lighting", {})
        label = "same light (the same render)" if lit == "same" else ("all" if per else lit)
        rows = [[k, str(g["n"]), _fmt(g["translation_mm_median"], ".1f"), _fmt(g["translation_mm_p90"], ".1f"),
                 _fmt(g["rotation_deg_median"], ".2f"), _fmt(g["rotation_deg_p90"], ".2f")]
                for k, g in [(label, goal), *per.items()]]
        lines += _md_table(["at the goal (no displacement): the estimate", "n", "‖t̂‖ mm (median)", "p90",
                            "‖θ̂‖ ° (median)", "p90"], rows)
        lines.append("")
    ps = result.get("per_scene", {})
    header = ["median error ratio per scene", *(f"{s:g} mm" for s in meta["translation_sizes_mm"]),
              *(f"{s:g}°" for s in meta["rotation_sizes_deg"]), "mixed t", "mixed r",
              "goal ‖t̂‖ mm"]
    rows = []
    for scene, a in ps.items():
        rows.append([scene, *(_fmt(v["ratio_median"], ".2f") for v in a["translation"].values()),
                     *(_fmt(v["ratio_median"], ".2f") for v in a["rotation"].values()),
                     _fmt(a["mixed"]["translation_ratio_median"], ".2f"), _fmt(a["mixed"]["rotation_ratio_median"], ".2f"),
                     _fmt(a.get("goal", {}).get("translation_mm_median"), ".1f")])
    lines += _md_table(header, rows)
    return "\n".join(lines)


def _clean(obj):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_outputs(result: dict, out_dir: str | Path) -> dict[str, Path]:
    """Write ``contraction.json`` (everything but the per-pair samples), ``samples.csv`` (one row
    per image pair) and ``contraction.png`` (error ratio vs displacement size) into ``out_dir``.
    Returns the paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "contraction.json", "csv": out / "samples.csv", "png": out / "contraction.png"}
    summary = {k: v for k, v in result.items() if k != "samples"}
    tmp = paths["json"].with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_clean(summary), indent=2))
    tmp.replace(paths["json"])
    samples = result.get("samples", [])
    if samples:
        with paths["csv"].open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(samples[0]))
            w.writeheader()
            for s in samples:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in s.items()})
    contraction_figure(result, paths["png"])
    return paths


def contraction_figure(result: dict, path: str | Path, dpi: int = 110) -> Path:
    """Two panels, error ratio vs displacement size (log x): pure translation (mm) and pure
    rotation (degrees). Median line with a median–p90 band, thin per-scene medians, the mixed
    medium-tier displacement as a diamond at its median size (bar up to its p90) and a dashed
    line at ratio 1 (no motion). The y axis stops at 3: larger ratios are drawn at the top edge,
    a clipped median with its value."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.5, 4.6), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    mx = result["mixed"]
    nan = lambda v: np.nan if v is None else v  # noqa: E731
    panels = [
        ("translation", "size_mm", "pure translation size (mm)", "translation error ratio |t̂ − t| / |t|",
         mx["translation_mm_median"], mx["translation_ratio_median"], mx["translation_ratio_p90"]),
        ("rotation", "size_deg", "pure rotation size (°)", "rotation error ratio |θû − θu| / |θu|",
         mx["rotation_deg_median"], mx["rotation_ratio_median"], mx["rotation_ratio_p90"]),
    ]
    scene_colours = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#17becf", "#937860", "#da8bc3"]
    for ax, (kind, size_key, xlabel, ylabel, mx_size, mx_med, mx_p90) in zip(axes, panels):
        rows = list(result[kind].values())
        x = np.array([r[size_key] for r in rows], float)
        med = np.array([nan(r["ratio_median"]) for r in rows], float)
        p90 = np.array([nan(r["ratio_p90"]) for r in rows], float)
        finite = np.concatenate([med, p90, [nan(mx_p90)]])
        finite = finite[np.isfinite(finite)]
        top = float(np.clip(1.1 * finite.max(), 1.25, 3.0)) if finite.size else 1.25
        clip = lambda v: np.minimum(v, top)  # noqa: E731
        for i, (scene, a) in enumerate(result.get("per_scene", {}).items()):
            ys = np.array([nan(r["ratio_median"]) for r in a[kind].values()], float)
            ax.plot(x, clip(ys), color=scene_colours[i % len(scene_colours)], lw=0.9, alpha=0.55, label=scene)
        ax.fill_between(x, clip(med), clip(p90), color="k", alpha=0.15, lw=0, label="median … p90")
        ax.plot(x, clip(med), "k-o", lw=2, ms=4, label="median (all scenes)")
        if mx_size is not None and mx_med is not None:
            ax.errorbar([mx_size], [min(mx_med, top)], yerr=[[0], [max(min(nan(mx_p90), top) - min(mx_med, top), 0)]],
                        fmt="D", color="#c03030", ms=7, capsize=3, label=f"mixed ({mx['tier']} tier)")
        ax.axhline(1.0, color="k", ls="--", lw=1)
        ax.text(0.99, 1.0, "no motion (1) ", transform=ax.get_yaxis_transform(), va="bottom", ha="right", fontsize=8,
                color="0.25", zorder=1)  # under the data
        ax.axhline(0.0, color="0.6", ls=":", lw=1)
        for xi, yi in zip(x, med):
            if np.isfinite(yi) and yi > top:  # a clipped median: its value, just under the top edge
                ax.plot([xi], [top], marker="^", color="k", ms=6, clip_on=False)
                ax.annotate(f"{yi:.1f}", (xi, top), textcoords="offset points", xytext=(7, -11), ha="left",
                            fontsize=7, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
        ax.set_xscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([f"{v:g}" for v in x])
        ax.minorticks_off()
        ax.set_xlim(x[0] / 1.3, max(x[-1], mx_size or 0) * 1.3)
        ax.set_ylim(-0.03 * top, top)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    meta = result["meta"]
    fig.suptitle(f"Estimator contraction: {result['estimator']} — {len(meta['scenes'])} scenes × "
                 f"{meta['views_per_scene']} views, camera {meta['camera']['width']}×{meta['camera']['height']}  "
                 "(< 1: PBVS shrinks the error)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


# ----------------------------------------------------------------------------------------------
# CLI body


def _plain(node):
    """A config node (or None) as plain Python."""
    if node is None:
        return None
    from omegaconf import OmegaConf

    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def diagnose(cfg) -> dict[str, Any]:
    """What ``python diagnose.py`` runs (conf/diagnose.yaml): build the estimator, run the
    diagnostic, write the outputs into ``cfg.out_dir`` and print the tables."""
    estimator_kind = str(cfg.estimator)
    if estimator_kind not in ESTIMATORS:
        raise VSLightningError(f"estimator={estimator_kind!r}: expected one of {list(ESTIMATORS)}")
    scenes = cfg.scenes
    if scenes is None:  # every held-out scene: the registry evaluate.py scene=all runs too
        from vs_lightning.sim.vssd import held_out_scenes

        scenes = held_out_scenes()
    if isinstance(scenes, str):
        scenes = [s.strip() for s in scenes.strip("[]").split(",") if s.strip()]
    scenes = [str(s) for s in scenes]
    check_settings(scenes, cfg.views_per_scene, cfg.seed, cfg.camera.width, cfg.camera.height)
    t0 = time.perf_counter()
    backend = str(cfg.get("backend", "torch"))
    keyframe_mm = cfg.get("keyframe_mm", 0.0)
    if isinstance(keyframe_mm, bool) or not isinstance(keyframe_mm, (int, float)) or not keyframe_mm >= 0:
        raise VSLightningError(f"keyframe_mm={keyframe_mm!r}: expected a distance in mm >= 0 (0: single pairs)")
    if keyframe_mm > 0 and estimator_kind != "cnn":
        raise VSLightningError(f"keyframe_mm={keyframe_mm:g}: estimator={estimator_kind} has no keyframe depth "
                               "(estimator=cnn)")
    estimator = make_estimator(estimator_kind, cfg.get("ckpt"), str(cfg.get("device", "cpu")), backend,
                               photometric=_plain(cfg.get("photometric")), keyframe_mm=float(keyframe_mm),
                               keyframe_settings=_plain(cfg.get("keyframe_depth")))
    load_s = time.perf_counter() - t0
    if cfg.get("threads") and estimator_kind == "cnn" and backend == "torch":
        import torch  # after the checkpoint's checks: a missing file is reported without importing torch

        torch.set_num_threads(int(cfg.threads))  # one thread: renders and the network alternate
    result = contraction_diagnostic(estimator, scenes=list(scenes), views_per_scene=int(cfg.views_per_scene),
                                    seed=int(cfg.seed), camera_width=int(cfg.camera.width),
                                    camera_height=int(cfg.camera.height), progress=bool(cfg.get("progress", True)),
                                    camera_fovy_deg=float(cfg.camera.get("fovy_deg", 60.0)), name=estimator_kind,
                                    lighting=str(cfg.get("lighting", "same")), keyframe_mm=float(keyframe_mm))
    result["meta"]["ckpt"] = str(cfg.ckpt) if estimator_kind == "cnn" else None
    if estimator_kind == "cnn":
        result["meta"]["backend"] = str(cfg.get("backend", "torch"))
        result["meta"]["photometric"] = _plain(cfg.get("photometric"))
        if keyframe_mm > 0:
            import dataclasses

            result["meta"]["keyframe_depth"] = dataclasses.asdict(estimator.keyframes)  # every setting, defaults too
    result["meta"]["seconds"]["load_estimator"] = load_s
    paths = write_outputs(result, cfg.out_dir)
    print(format_tables(result))
    s = result["meta"]["seconds"]
    print(f"\n{result['meta']['pairs']} pairs in {s['total']:.1f} s (build {s['build']:.1f}, views {s['sample_views']:.1f}, "
          f"render {s['render']:.1f}, estimate {s['estimate']:.1f}; {result['meta']['ms_per_estimate']:.1f} ms/estimate)")
    print(f"results in {paths['json'].parent}")
    return result
