"""The contraction diagnostic's views and displacements, and its loop over them
(:func:`contraction_diagnostic`): the desired views of held-out scenes in the diagnostic's own seed
space, the pure translations, pure rotations, the mixed displacement and the goal of each, rendered
and estimated (see :mod:`vs_lightning.servo.contraction`)."""
from __future__ import annotations

import time
import zlib
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import axis_angle_to_matrix, make_transform, relative_pose
from vs_lightning.servo.contraction.statistics import (MIXED_TIER, ROTATION_SIZES_DEG, TRANSLATION_SIZES_MM,
                                                       aggregate, sample_metrics, summary)

__all__ = ["TRANSLATION_SIZES_MM", "ROTATION_SIZES_DEG", "MIXED_TIER", "SEED_SPACE", "view_rng", "displacements",
           "check_settings", "contraction_diagnostic"]

#: first word of every view's SeedSequence: keeps these views apart from the benchmark's episodes
SEED_SPACE = 0xC0417AC7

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


def unit_vector(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def view_rng(seed: int, scene: str, view: int) -> np.random.Generator:
    """The random stream of the diagnostic's ``view`` of ``scene`` (its desired pose, then its
    displacements): ``SeedSequence([SEED_SPACE, seed, scene id, view])``, the scene id its index
    in :data:`vs_lightning.sim.vssd.SCENES` (a stable hash of the name for other scenes)."""
    from vs_lightning.sim.vssd import SCENES

    scene_id = SCENES.index(scene) if scene in SCENES else zlib.crc32(scene.encode())
    return np.random.default_rng(np.random.SeedSequence([SEED_SPACE, int(seed), scene_id, int(view)]))


def valid_position(info, p: np.ndarray) -> bool:
    """The same test :func:`~vs_lightning.servo.episodes.make_episodes` applies to initial cameras."""
    return bool(np.all(p > info.scene_min) and np.all(p < info.scene_max) and not info.inside_obstacle(p[None])[0])


def displacements(info, rng: np.random.Generator, T_w_cs: np.ndarray) -> list[tuple[str, float, np.ndarray]]:
    """The view's displacements ``(kind, size, T_cs_c)``: pure translations (size in mm), pure
    rotations (size in degrees), one mixed medium-tier one (size = its translation in mm), then
    the goal (size 0: no displacement).

    A translated camera that would leave the scene or enter an obstacle draws a new direction
    (up to 100 tries, as the benchmark does for its initial cameras)."""
    from vs_lightning.servo.episodes import TIERS, random_displacement

    out = []
    for s_mm in TRANSLATION_SIZES_MM:
        for _ in range(100):
            D = make_transform(np.eye(3), unit_vector(rng) * s_mm / 1000.0)
            if valid_position(info, (T_w_cs @ D)[:3, 3]):
                break
        out.append(("translation", s_mm, D))
    for s_deg in ROTATION_SIZES_DEG:
        out.append(("rotation", s_deg, make_transform(axis_angle_to_matrix(unit_vector(rng) * np.radians(s_deg)), np.zeros(3))))
    t_range, r_range = TIERS[MIXED_TIER]
    t_scale = float(info.meta.get("tier_scale", 1.0))
    for _ in range(100):
        D = random_displacement(rng, t_range, r_range, t_scale)
        if valid_position(info, (T_w_cs @ D)[:3, 3]):
            break
    out.append(("mixed", 1000.0 * float(np.linalg.norm(D[:3, 3])), D))
    out.append(("goal", 0.0, np.eye(4)))  # draws nothing: the other displacements are as before
    return out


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
            disp = displacements(info, rng, T_w_cs)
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
                    T_c_k = make_transform(np.eye(3), unit_vector(kf_rng) * keyframe_mm / 1000.0)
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
                                **sample_metrics(Tt, Te)})
            bar.set_postfix_str(scene)
            bar.update()
        del renderer, info
    bar.close()

    result = {"estimator": name, **aggregate(samples)}
    result["per_scene"] = {s: aggregate([x for x in samples if x["scene"] == s]) for s in scenes}
    result["summary"] = summary(result)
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
