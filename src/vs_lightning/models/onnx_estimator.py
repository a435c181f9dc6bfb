"""The CNN's servo step on ONNX Runtime: the fast inference path (torch only to export).

A servo loop compares every current image with one desired image, so networks that split into
a per-image encoder and the rest (``encode`` / ``pose_from_features``: the CPU preset's
``FlowNetCRigidPose``) run as two graphs:

* ``encoder.onnx``: ``image (N, 3, H, W) -> conv2, conv3`` — the desired image is preprocessed
  and encoded once per episode (:meth:`OnnxPoseEstimator.set_desired`);
* ``matcher.onnx``: ``current (1, 3, H, W), desired conv2, desired conv3 -> flow, inverse
  depth, confidence`` — the current image's encoder, matching and head, for both image orders
  when the network infers symmetrically;
* the pose solve (damped weighted least squares + Gauss–Newton, the symmetric average) in
  float64 numpy (:func:`rigid_pose_numpy`, a port of ``FlowNetCRigidPose.solve`` /
  ``pose_from_features``): a 6×6 solve is one LAPACK call here but hundreds of tiny graph
  nodes in ONNX, which has no linear-algebra ops.

Other networks export as one graph ``(current, desired) -> pose``. The graphs are exported from
a checkpoint on first use into a cache folder keyed by the checkpoint's content
(``$VS_LIGHTNING_CACHE`` or ``~/.cache/vs_lightning``, ``onnx/<sha256[:16]>-<code digest>/``) and checked
against the eager network there (``max_abs_diff`` in its ``servo.json``); later loads import
only numpy, OpenCV and onnxruntime. Preprocessing is :mod:`vs_lightning.preprocess`'s.

A cache entry can be damaged after it was written (a partial copy, a full disk, bit rot): its
``servo.json`` records the SHA-256 of every graph and of its own content, and a load checks
them. A mismatch, a missing or unreadable file, or a graph ONNX Runtime cannot load rebuilds the
entry from the checkpoint, saying so in one line (which folder, why), instead of failing.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import quaternion_to_matrix
from vs_lightning.models.rigid_solve import rigid_pose_numpy, solver_settings
from vs_lightning.preprocess import FLOWNET_MEAN_RGB, preprocess_array
from vs_lightning.provenance import file_digest

__all__ = ["OnnxPoseEstimator", "export_servo_graphs", "cache_dir_for", "cache_damage"]

#: bump when the exported graphs change meaning (invalidates every cache entry)
GRAPH_VERSION = 2
#: the sources (relative to the package) the exported graphs come from
NETWORK_SOURCES = ("models/flownet.py", "models/rigid.py", "models/resnet.py", "models/head.py", "models/photometric.py",
                   "models/estimator.py", "models/rigid_solve.py", "preprocess.py", "models/onnx_estimator.py",
                   "models/onnx_export.py",
                   "geometry.py", "geometry_torch.py", "camera.py")


def cache_dir_for(ckpt: str | os.PathLike) -> Path:
    """Where the servo graphs of ``ckpt`` are cached: keyed by the file's SHA-256, the digest of
    the network's code (:data:`NETWORK_SOURCES`: a changed network must not run an old graph)
    and :data:`GRAPH_VERSION`."""
    from vs_lightning.provenance import source_digest

    root = Path(os.environ.get("VS_LIGHTNING_CACHE") or Path.home() / ".cache" / "vs_lightning")
    return root / "onnx" / f"{file_digest(ckpt)[:16]}-{source_digest(*NETWORK_SOURCES)}-v{GRAPH_VERSION}"


def export_servo_graphs(ckpt: str | os.PathLike, out_dir: str | os.PathLike, opset: int = 17,
                        atol: float = 1e-5, rtol: float = 1e-4) -> dict[str, Any]:
    """Export ``ckpt``'s network as the servo graphs (module docstring) into ``out_dir`` and check
    them against the eager network with onnxruntime (``|onnx − torch| ≤ atol + rtol·|torch|`` on
    the poses of random inputs); returns (and writes) ``servo.json``.
    Files are written under temporary names and renamed, ``servo.json`` (with the graphs'
    SHA-256) last, so a failed export leaves no cache entry that loads."""
    import torch
    from torch import nn

    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.head import normalize_pose
    from vs_lightning.models.onnx_export import PoseExportWrapper, check_outputs, export_graph, inference_form

    est = PoseEstimator.from_checkpoint(ckpt, device="cpu")
    h, w = est.image_size
    eager = est.net.eval()
    net = inference_form(eager, (h, w))  # what the graphs are traced from; checked against eager below
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "servo.json").unlink(missing_ok=True)  # the entry is invalid until its new record is written
    gen = torch.Generator().manual_seed(0)
    cur, des = torch.randn(2, 3, h, w, generator=gen), torch.randn(2, 3, h, w, generator=gen)
    split = hasattr(net, "encode") and hasattr(net, "pose_from_features")

    class Encoder(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, image):
            return self.net.encode(image)

    class Matcher(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, current, desired2, desired3):
            c2, c3 = self.net.encode(current)
            if self.net.symmetric:  # rows: (current, desired), (desired, current)
                flows, inv_depth, confidence = self.net.maps_from(
                    torch.cat([c2, desired2]), torch.cat([c3, desired3]), torch.cat([desired2, c2]),
                    torch.cat([desired3, c3]))
            else:
                flows, inv_depth, confidence = self.net.maps_from(c2, c3, desired2, desired3)
            return flows[0], inv_depth, confidence

    files = {}
    with torch.no_grad():
        ref = normalize_pose(eager(cur, des)).numpy()
        if split:
            d2, d3 = net.encode(des)
            files["encoder.onnx"] = export_graph(Encoder(), (des,), ["image"], ["conv2", "conv3"], out / "encoder.onnx",
                                                 opset)
            files["matcher.onnx"] = export_graph(Matcher(), (cur[:1], d2[:1], d3[:1]),
                                                 ["current", "desired2", "desired3"], ["flow", "inv_depth", "confidence"],
                                                 out / "matcher.onnx", opset, dynamic_batch=False)
            solver = {**solver_settings(net), "grid_uv": net.grid_uv[0].numpy().astype(float).tolist()}
        else:
            files["pair.onnx"] = export_graph(PoseExportWrapper(net), (cur, des), ["current", "desired"], ["pose"],
                                              out / "pair.onnx", opset)
    meta = {"source": str(ckpt), "image_size": [h, w], "mean": list(est.mean), "split": split,
            "model": type(net).__name__, "graph_version": GRAPH_VERSION}
    if split:
        meta["solver"] = solver
    probe = OnnxPoseEstimator(files, meta, threads=1)
    got = np.concatenate([probe.predict_pose_tensors(cur[i:i + 1].numpy(), des[i:i + 1].numpy())
                          for i in range(len(cur))])
    ok, diff = check_outputs(got, ref, atol, rtol)
    if not ok:
        for f in files.values():
            f.unlink(missing_ok=True)
        raise VSLightningError(f"ONNX servo graphs of {ckpt}: outputs differ from PyTorch by {diff:.2e} "
                               f"(more than {atol:g} + {rtol:g}·|value|); use controller.backend=torch")
    for name, tmp in files.items():
        os.replace(tmp, out / name)
    meta["max_abs_diff"] = diff
    meta["sha256"] = {name: file_digest(out / name) for name in files}
    meta["record_sha256"] = record_digest(meta)
    tmp = out / f"servo.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, out / "servo.json")
    return meta


def record_digest(meta: dict[str, Any]) -> str:
    """SHA-256 of ``servo.json``'s content but this digest itself: a damaged number in the
    solver settings would still parse as JSON and change every pose."""
    return hashlib.sha256(json.dumps({k: v for k, v in meta.items() if k != "record_sha256"},
                                     sort_keys=True).encode()).hexdigest()


def cache_damage(folder: str | os.PathLike) -> str | None:
    """Why the cache entry in ``folder`` cannot be used as it is; ``None``: intact."""
    folder = Path(folder)
    record = folder / "servo.json"
    if not record.is_file():
        return "servo.json is missing"
    try:
        meta = json.loads(record.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"servo.json is unreadable ({type(exc).__name__})"
    if not isinstance(meta, dict) or meta.get("graph_version") != GRAPH_VERSION:
        return f"servo.json is not a graph version {GRAPH_VERSION} record"
    if not isinstance(meta.get("sha256"), dict) or meta.get("record_sha256") != record_digest(meta):
        return "servo.json does not match its recorded SHA-256"
    for name, digest in meta["sha256"].items():
        if not (folder / name).is_file():
            return f"{name} is missing"
        if file_digest(folder / name) != digest:
            return f"{name} does not match its recorded SHA-256"
    return None


class OnnxPoseEstimator:
    """``T_c_cs`` from two RGB images on ONNX Runtime (see the module docstring); a
    :class:`~vs_lightning.models.estimator.RelativePoseEstimator`.

    ``set_desired(rgb)`` once per episode, then ``predict(current_rgb)`` per iteration; or
    ``predict(current_rgb, desired_rgb)`` (the desired image is re-encoded only when it is a
    different array). Images: uint8 H×W×3 RGB, any size (resized to the network's). The graphs
    take one pair per call (the servo loop's case); ``predict_batch`` runs its pairs in turn,
    encoding each distinct desired image once.
    """

    def __init__(self, graphs: dict[str, str | os.PathLike], meta: dict[str, Any], threads: int = 1):
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = max(1, int(threads))
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3
        so.add_session_config_entry("session.set_denormal_as_zero", "1")
        providers = ["CPUExecutionProvider"]
        self.meta = dict(meta)
        self.image_size = tuple(int(v) for v in meta["image_size"])
        self.mean = tuple(float(m) for m in meta.get("mean") or FLOWNET_MEAN_RGB)
        self.split = bool(meta["split"])
        if self.split:
            self.meta["solver"] = {**meta["solver"], "grid_uv": np.asarray(meta["solver"]["grid_uv"], np.float64)}
        if self.split:
            self._encoder = ort.InferenceSession(str(graphs["encoder.onnx"]), so, providers=providers)
            self._matcher = ort.InferenceSession(str(graphs["matcher.onnx"]), so, providers=providers)
            # an input the graph does not read is dropped at export (e.g. desired conv2 without fine matching)
            self._matcher_inputs = {i.name for i in self._matcher.get_inputs()}
        else:
            self._pair = ort.InferenceSession(str(graphs["pair.onnx"]), so, providers=providers)
        self._desired_rgb = None
        self._desired = None  # preprocessed (1, 3, H, W) or its encoder outputs

    @classmethod
    def from_checkpoint(cls, ckpt: str | os.PathLike, threads: int = 1, cache: str | os.PathLike | None = None
                        ) -> "OnnxPoseEstimator":
        """Load the cached servo graphs of ``ckpt``, exporting them first if needed (needs torch once)."""
        ckpt = Path(ckpt)
        folder = Path(cache) if cache is not None else cache_dir_for(ckpt) if ckpt.is_file() else None
        return cls.cached(ckpt, folder, lambda: export_servo_graphs(ckpt, folder), threads)

    @classmethod
    def cached(cls, ckpt: Path, folder: Path | None, build, threads: int = 1, first_use: str | None = None
               ) -> "OnnxPoseEstimator":
        """The estimator of the cache entry ``folder`` of ``ckpt``; ``build()`` (writing the entry,
        returning its ``servo.json`` record) when it is missing — saying ``first_use`` if given —
        or damaged — saying which folder and why."""
        if not ckpt.is_file():
            raise VSLightningError(f"checkpoint {str(ckpt)!r} not found")
        exported = (folder / "servo.json").is_file()  # else the first use
        damage = cache_damage(folder) if exported else None
        if exported and damage is None:
            meta = json.loads((folder / "servo.json").read_text())
            try:
                return cls({n: folder / n for n in meta["sha256"]}, meta, threads)
            except Exception as exc:  # noqa: BLE001 - e.g. onnxruntime's INVALID_PROTOBUF: rebuilt below
                damage = f"ONNX Runtime cannot load it ({type(exc).__name__}: {_first_line(exc)})"
        if damage:
            print(f"onnx cache {folder}: {damage}; rebuilding it from {ckpt}", file=sys.stderr)
        elif first_use:
            print(first_use, file=sys.stderr)
        meta = build()
        return cls({n: folder / n for n in meta["sha256"]}, meta, threads)

    # ------------------------------------------------------------------ the network's maps (the CNN pipeline's backend)
    @property
    def solver(self) -> dict[str, Any]:
        """The rigid solve's settings (:func:`~vs_lightning.models.rigid_solve.solver_settings`; split networks)."""
        return self.meta["solver"]

    def input(self, rgb: np.ndarray, what: str) -> np.ndarray:
        """uint8 H×W×3 RGB → the network input ``(1, 3, H, W)`` float32 (``what`` names it in an error)."""
        if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise VSLightningError(f"{what}: expected a uint8 H×W×3 RGB image, got "
                                   f"{getattr(rgb, 'dtype', type(rgb).__name__)} {getattr(rgb, 'shape', '')}")
        return preprocess_array(rgb, self.image_size, self.mean)[None]

    def encode(self, x: np.ndarray) -> list[np.ndarray]:
        """The encoder's features ``[conv2, conv3]`` of a network input ``(1, 3, H, W)`` (split networks)."""
        return self._encoder.run(None, {"image": x})

    def maps(self, x: np.ndarray, desired_features) -> list[np.ndarray]:
        """``[flow, inv_depth, confidence]``, each ``(B, ·, h, w)`` float32, of the current input ``x``
        ``(1, 3, H, W)`` against the desired image's :meth:`encode` — rows (current, desired) and,
        from a symmetric network, (desired, current)."""
        return self._matcher.run(None, self.matcher_feeds(x, desired_features))

    def matcher_feeds(self, x: np.ndarray, desired_features) -> dict[str, np.ndarray]:
        """The matcher graph's inputs for :meth:`maps` (an input the graph does not read is left out)."""
        d2, d3 = desired_features
        feeds = {"current": x, "desired2": d2, "desired3": d3}
        return {k: v for k, v in feeds.items() if k in self._matcher_inputs}

    def set_desired(self, desired_rgb: np.ndarray) -> None:
        """Preprocess (and encode) the desired image once."""
        x = self.input(desired_rgb, "desired")
        self._desired = self.encode(x) if self.split else x
        self._desired_rgb = desired_rgb

    # ------------------------------------------------------------------ prediction (the network's own estimate)
    def predict_pose_tensors(self, current: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``(N, 7)`` poses of preprocessed ``(N, 3, H, W)`` float32 batches."""
        current = np.ascontiguousarray(current, np.float32)
        desired = np.ascontiguousarray(desired, np.float32)
        if self.split:
            return rigid_pose_numpy(*self.maps(current, self.encode(desired)), **self.solver)[None]
        return self._pair.run(None, {"current": current, "desired": desired})[0]

    def predict_pose(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """``(7,)`` float64 ``[t (m), q wxyz]`` of the desired camera in the current camera."""
        if desired_rgb is not None and desired_rgb is not self._desired_rgb:
            self.set_desired(desired_rgb)
        if self._desired is None:
            raise VSLightningError("OnnxPoseEstimator: call set_desired(desired_rgb) before predict(current_rgb)")
        x = self.input(current_rgb, "current")
        if self.split:
            pose = rigid_pose_numpy(*self.maps(x, self._desired), **self.solver)[None]
        else:
            pose = self._pair.run(None, {"current": x, "desired": self._desired})[0]
        return pose[0].astype(np.float64)

    def predict(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """``T_c_cs`` (4×4 float64): the desired camera's pose in the current camera frame."""
        p = self.predict_pose(current_rgb, desired_rgb)
        T = np.eye(4)
        T[:3, :3] = quaternion_to_matrix(p[None, 3:])[0]
        T[:3, 3] = p[:3]
        return T

    def predict_pose_batch(self, currents, desireds) -> np.ndarray:
        """``(N, 7)`` float64 poses of N pairs (in turn; a desired image repeated as the same
        array is encoded once)."""
        if len(currents) != len(desireds):
            raise VSLightningError(f"predict_batch: {len(currents)} current images but {len(desireds)} desired images")
        return np.stack([self.predict_pose(c, d) for c, d in zip(currents, desireds)]) if len(currents) else np.zeros((0, 7))

    def predict_batch(self, currents, desireds) -> np.ndarray:
        """``(N, 4, 4)`` float64 ``T_c_cs`` of N pairs (as :meth:`predict`, pair by pair)."""
        if len(currents) != len(desireds):
            raise VSLightningError(f"predict_batch: {len(currents)} current images but {len(desireds)} desired images")
        return np.stack([self.predict(c, d) for c, d in zip(currents, desireds)]) if len(currents) else np.zeros((0, 4, 4))

    __call__ = predict


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0][:200] if lines else ""


