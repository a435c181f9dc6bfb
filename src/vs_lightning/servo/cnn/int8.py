"""The CNN's servo graphs with int8 convolutions (``controller.backend=onnx_int8``).

The servo step of :mod:`vs_lightning.models.onnx_estimator` spends most of its time in
convolutions; this CPU path quantizes the ``Conv`` nodes of the two graphs (``encoder.onnx``,
``matcher.onnx``) to int8 with ONNX Runtime's static QDQ quantization: weights per output
channel (symmetric int8), activations per tensor (asymmetric uint8), ranges at the
:data:`CALIBRATION_PERCENTILE` percentile of real image pairs. The convolutions that output the
maps the pose is solved from (flow, inverse depth, confidence: :func:`quantized_convolutions`),
the correlations, the transposed convolutions of the FlowNet decoder, the normalisation and the
pose solve stay float (quantizing the transposed convolutions too was slower; the float64 pose
solve is outside the graphs anyway).

**Calibration data** are rendered, never read from the benchmark: ``CALIBRATION_SCENES`` scenes of
the renderer's *training* family (indices from :data:`CALIBRATION_INDEX`, disjoint from every data
set's and from the on-policy runs'), medium-tier episodes there, and for each episode the current
view at fractions :data:`CALIBRATION_FRACTIONS` of the way from its start pose to the desired
pose — far, near and at the goal, as a servo run sees them.

**Symmetry at the goal.** The matcher encodes the current image itself while the desired image's
features come from the encoder graph once per episode; both graphs are calibrated on the same
images (the pairs' current views), so the shared convolutions get the same ranges and the two
encodings of one image agree to rounding — checked at build: an image paired with itself must give
less than :data:`GOAL_TOLERANCE_M` of translation (the float graphs give 0; the shipped model's
int8 graphs ≈ 0.006 mm, against the controller's 1 mm stop threshold).

The int8 graphs are cached next to the float ones (``<float entry>-int8-<calibration code digest>/``) with the same
integrity record (:func:`~vs_lightning.models.onnx_estimator.cache_damage`); ``servo.json``
records the calibration and the check against the float graphs on held-out pairs
(``int8_check``: translation / rotation differences of the poses).
"""
from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError

__all__ = ["CALIBRATION_INDEX", "CALIBRATION_FRACTIONS", "calibration_pairs", "int8_cache_dir",
           "export_int8_graphs", "load_int8_estimator", "quantized_convolutions"]

#: first training-family scene index the calibration renders (data sets use 0…num_scenes − 1,
#: the on-policy and stop-rule runs 100,000 + k)
CALIBRATION_INDEX = 200_000
CALIBRATION_SCENES = 6
CALIBRATION_EPISODES = 4
#: where between an episode's start (1) and its desired pose (0) the current views are taken
CALIBRATION_FRACTIONS = (1.0, 0.5, 0.2, 0.05, 0.0)
#: pairs of the last scene are held out of calibration and compared with the float graphs
HELD_OUT_SCENES = 1
#: activation ranges: this percentile of each tensor's calibration values (min/max lets rare
#: outliers set the step: 0.75 mm median difference to the float graphs 1–2 mm from the goal,
#: against 0.35 mm with 99.99 and the map outputs in float; 99.9 clips the large flows, 18 mm at
#: the episodes' start; docs/performance.md)
CALIBRATION_PERCENTILE = 99.99
#: convolutions with at most this many output channels (the maps the pose is solved from) stay float
FLOAT_OUTPUT_CHANNELS = 2
#: the sources (relative to the package) the calibration pairs and the quantization come from
CALIBRATION_SOURCES = ("servo/cnn/int8.py", "sim", "servo/episodes.py")
#: the most translation an image paired with itself may give (m): 1/20 of the 1 mm stop threshold
GOAL_TOLERANCE_M = 5e-5


def int8_cache_dir(ckpt: str | os.PathLike) -> Path:
    """Where the int8 servo graphs of ``ckpt`` are cached: next to the float entry, keyed also
    by the code that renders the calibration pairs and quantizes (:data:`CALIBRATION_SOURCES`)."""
    from vs_lightning.models.onnx_estimator import cache_dir_for
    from vs_lightning.provenance import source_digest

    folder = cache_dir_for(ckpt)
    return folder.with_name(f"{folder.name}-int8-{source_digest(*CALIBRATION_SOURCES)}")


def _interpolated(T_w_cs: np.ndarray, T_w_c0: np.ndarray, s: float) -> np.ndarray:
    """The pose a fraction ``s`` of the way from ``T_w_cs`` (s = 0) to ``T_w_c0`` (s = 1):
    position linearly, orientation along the geodesic."""
    from scipy.spatial.transform import Rotation, Slerp

    rots = Rotation.from_matrix(np.stack([T_w_cs[:3, :3], T_w_c0[:3, :3]]))
    T = np.eye(4)
    T[:3, :3] = Slerp([0.0, 1.0], rots)([s]).as_matrix()[0]
    T[:3, 3] = (1 - s) * T_w_cs[:3, 3] + s * T_w_c0[:3, 3]
    return T


def calibration_pairs(n_scenes: int = CALIBRATION_SCENES, episodes: int = CALIBRATION_EPISODES,
                      width: int = 160, height: int = 120, fovy_deg: float = 60.0, seed: int = 0,
                      progress: bool = True) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Per scene, ``(current, desired)`` uint8 ``(height, width, 3)`` RGB pairs in training-family
    scenes (module docstring): ``episodes`` medium-tier episodes × :data:`CALIBRATION_FRACTIONS`."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.training_scenes import build_reachable_training_scene

    cam = PinholeCamera.from_fov(int(width), int(height), float(fovy_deg), 0.02, 80.0)
    scenes = []
    for k in range(3 * int(n_scenes)):  # a scene where no desired view can be drawn is passed over
        if len(scenes) == int(n_scenes):
            break
        index = CALIBRATION_INDEX + k
        renderer, info = build_reachable_training_scene(lambda: Renderer(cam), index, int(seed), k % 3 == 2)
        try:
            eps = make_episodes(info, renderer, "medium", int(episodes), int(seed))
        except VSLightningError:
            continue
        pairs = []
        for ep in eps:
            desired = renderer.render(ep.T_w_cs)[0]
            pairs += [(renderer.render(_interpolated(ep.T_w_cs, ep.T_w_c0, s))[0], desired)
                      for s in CALIBRATION_FRACTIONS]
        scenes.append(pairs)
        if progress:
            print(f"int8 calibration: scene {len(scenes)}/{n_scenes} rendered ({info.name}, {len(pairs)} pairs)",
                  file=sys.stderr)
        del renderer, info
    if len(scenes) < int(n_scenes):
        raise VSLightningError(f"int8 calibration: only {len(scenes)} of {n_scenes} training-family scenes from index "
                               f"{CALIBRATION_INDEX} gave episodes")
    return scenes


def quantized_convolutions(model_path: str | os.PathLike) -> list[str]:
    """The ``Conv`` nodes of the graph at ``model_path`` that are quantized: all but the
    map-output ones (≤ :data:`FLOAT_OUTPUT_CHANNELS` output channels — the flow predictions of
    every decoder level, the refinement's last convolution, the head's inverse depth and
    confidence). Those carry the metric result in their values and cost little."""
    import onnx

    model = onnx.load(str(model_path))
    weights = {t.name: tuple(t.dims) for t in model.graph.initializer}
    return [n.name for n in model.graph.node
            if n.op_type == "Conv" and weights.get(n.input[1], (FLOAT_OUTPUT_CHANNELS + 1,))[0] > FLOAT_OUTPUT_CHANNELS]


def _pose_differences(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (mm) and rotation (°) differences of ``(N, 7)`` poses ``[t, q wxyz]``."""
    dt = 1000.0 * np.linalg.norm(a[:, :3] - b[:, :3], axis=1)
    dots = np.clip(np.abs(np.sum(a[:, 3:] * b[:, 3:], axis=1)), 0.0, 1.0)
    return dt, np.degrees(2 * np.arccos(dots))


def export_int8_graphs(ckpt: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                       pairs: list[list[tuple[np.ndarray, np.ndarray]]] | None = None,
                       progress: bool = True) -> dict[str, Any]:
    """Quantize ``ckpt``'s float servo graphs (exported first if needed) into ``out_dir``
    (default :func:`int8_cache_dir`), calibrated on ``pairs`` (default
    :func:`calibration_pairs`; the last :data:`HELD_OUT_SCENES` scene(s) are only compared);
    returns (and writes, last) ``servo.json``."""
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType,
                                          quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, record_digest, cache_dir_for
    from vs_lightning.provenance import file_digest

    t0 = time.perf_counter()
    ref = OnnxPoseEstimator.from_checkpoint(ckpt)
    if not ref.split:
        raise VSLightningError(f"controller.backend=onnx_int8: {ckpt} holds a {ref.meta['model']}, which exports as one "
                               "graph; int8 servo graphs exist for the encoder/matcher networks (FlowNetCRigidPose)")
    src = cache_dir_for(ckpt)
    out = Path(out_dir) if out_dir is not None else int8_cache_dir(ckpt)
    out.mkdir(parents=True, exist_ok=True)
    (out / "servo.json").unlink(missing_ok=True)  # invalid until the new record is written
    scenes = pairs if pairs is not None else calibration_pairs(progress=progress)
    if len(scenes) <= HELD_OUT_SCENES:
        raise VSLightningError(f"int8 calibration: {len(scenes)} scene(s) of pairs; expected more than {HELD_OUT_SCENES}")
    calib = [p for s in scenes[:-HELD_OUT_SCENES] for p in s]
    held = [p for s in scenes[-HELD_OUT_SCENES:] for p in s]
    cur = [ref.input(c, "calibration current") for c, _ in calib]
    des_feats = [ref.encode(ref.input(d, "calibration desired")) for _, d in calib]

    class Feeds(CalibrationDataReader):
        def __init__(self, feeds):
            self._it = iter(feeds)

        def get_next(self):
            return next(self._it, None)

    matcher_feeds = [ref.matcher_feeds(x, d) for x, d in zip(cur, des_feats)]
    graphs = {"encoder.onnx": [{"image": x} for x in cur], "matcher.onnx": matcher_feeds}
    tmp = {}
    # quiet ONNX Runtime's quantization tools (Hydra programs log INFO): one summary line is printed below
    logging.getLogger("onnxruntime.quantization").setLevel(logging.WARNING)
    for name, feeds in graphs.items():
        pre = out / f"{name}.{os.getpid()}.pre.onnx"
        dst = out / f"{name}.{os.getpid()}.tmp"
        quant_pre_process(str(src / name), str(pre))
        with contextlib.redirect_stdout(io.StringIO()):  # the histogram calibrator prints its progress
            quantize_static(str(pre), str(dst), Feeds(feeds), quant_format=QuantFormat.QDQ, op_types_to_quantize=["Conv"],
                            nodes_to_quantize=quantized_convolutions(pre), per_channel=True,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            calibrate_method=CalibrationMethod.Percentile,
                            extra_options={"CalibPercentile": CALIBRATION_PERCENTILE})
        pre.unlink(missing_ok=True)
        tmp[name] = dst
    for leftover in out.glob("*.onnx.data"):  # the calibrator's augmented model, if it left one
        leftover.unlink(missing_ok=True)
    meta = {**{k: v for k, v in ref.meta.items() if k not in ("sha256", "record_sha256", "max_abs_diff")},
            "solver": {**ref.meta["solver"], "grid_uv": np.asarray(ref.meta["solver"]["grid_uv"]).tolist()},
            "precision": "int8", "float_entry": src.name}
    q = OnnxPoseEstimator(tmp, meta, threads=1)
    # the check: held-out pairs against the float graphs, and an image paired with itself
    got = np.stack([q.predict_pose(c, d) for c, d in held])
    want = np.stack([ref.predict_pose(c, d) for c, d in held])
    dt, dr = _pose_differences(got, want)
    goal = max(float(np.linalg.norm(q.predict_pose(d, d)[:3])) for _, d in held[:: len(CALIBRATION_FRACTIONS)])
    if goal > GOAL_TOLERANCE_M:
        for f in tmp.values():
            f.unlink(missing_ok=True)
        raise VSLightningError(f"int8 servo graphs of {ckpt}: an image paired with itself gives {1000 * goal:.3f} mm "
                               "(the encoder and the matcher quantized differently); use controller.backend=onnx")
    for name, f in tmp.items():
        os.replace(f, out / name)
    meta["calibration"] = {"scenes": len(scenes) - HELD_OUT_SCENES, "pairs": len(calib), "first_index": CALIBRATION_INDEX,
                           "fractions": list(CALIBRATION_FRACTIONS),
                           "method": f"activations: percentile {CALIBRATION_PERCENTILE}; weights per channel; "
                                     f"convolutions with <= {FLOAT_OUTPUT_CHANNELS} outputs in float"}
    meta["int8_check"] = {"pairs": len(held), "translation_mm_median": float(np.median(dt)),
                          "translation_mm_p90": float(np.percentile(dt, 90)),
                          "rotation_deg_median": float(np.median(dr)), "rotation_deg_p90": float(np.percentile(dr, 90)),
                          "goal_translation_m": goal, "build_s": round(time.perf_counter() - t0, 1)}
    meta["sha256"] = {name: file_digest(out / name) for name in tmp}
    meta["record_sha256"] = record_digest(meta)
    rec = out / f"servo.json.{os.getpid()}.tmp"
    rec.write_text(json.dumps(meta, indent=2))
    os.replace(rec, out / "servo.json")
    if progress:
        c = meta["int8_check"]
        print(f"int8 servo graphs {out}: {len(calib)} calibration pairs; against the float graphs on {len(held)} "
              f"held-out pairs: translation {c['translation_mm_median']:.2f} mm median, "
              f"{c['translation_mm_p90']:.2f} mm p90 ({c['build_s']:.0f} s)", file=sys.stderr)
    return meta


def load_int8_estimator(ckpt: str | os.PathLike, threads: int = 1, cache: str | os.PathLike | None = None):
    """The int8 :class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator` of ``ckpt``:
    from the cache, built first when missing or damaged (rendering its calibration pairs)."""
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

    ckpt = Path(ckpt)
    folder = Path(cache) if cache is not None else int8_cache_dir(ckpt) if ckpt.is_file() else None
    return OnnxPoseEstimator.cached(
        ckpt, folder, lambda: export_int8_graphs(ckpt, folder), threads,
        first_use=f"int8 servo graphs of {ckpt}: first use, calibrating on rendered training-family scenes "
                  "(once per checkpoint)")
