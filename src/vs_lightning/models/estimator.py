"""Inference without Lightning: the estimator interface :class:`RelativePoseEstimator` and its
eager implementation :class:`PoseEstimator` (the ONNX Runtime one is
:class:`vs_lightning.models.onnx_estimator.OnnxPoseEstimator`).

Loads a training checkpoint (``checkpoints/best.ckpt`` or ``last.ckpt``), rebuilds the
network from the checkpoint's ``hyper_parameters`` and preprocesses images exactly as
training did (:func:`vs_lightning.preprocess.preprocess_array` with the stored
``image_size`` and ``mean``). Imports torch/numpy (+ OpenCV through the preprocessing and
Hydra's ``instantiate`` for the network), not Lightning, so start-up stays short.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import nn

from vs_lightning.errors import VSLightningError
from vs_lightning.models.head import normalize_pose
from vs_lightning.models.utils import build_net

__all__ = ["RelativePoseEstimator", "PoseEstimator", "load_checkpoint", "build_net_from_hparams"]


@runtime_checkable
class RelativePoseEstimator(Protocol):
    """What the CNN feature, the live loop and the contraction diagnostic ask of a pose network.

    Images are uint8 H×W×3 RGB of any size (resized to ``image_size = (H, W)``, the network's
    input). Poses are ``T_c_cs``: the desired camera in the current camera frame (OpenCV frames,
    metres), as 4×4 float64 matrices, or as ``[t (m), q wxyz, w >= 0]`` (7,) vectors.
    Implemented by :class:`PoseEstimator` (eager PyTorch, any device) and
    :class:`~vs_lightning.models.onnx_estimator.OnnxPoseEstimator` (ONNX Runtime, CPU).
    """

    image_size: tuple[int, int]

    def set_desired(self, desired_rgb: np.ndarray) -> None:
        """Keep the desired image for the calls that pass none (once per servo episode)."""

    def predict_pose(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """(7,) pose of one pair (``desired_rgb=None``: the one of :meth:`set_desired`)."""

    def predict(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """(4, 4) ``T_c_cs`` of one pair (``desired_rgb=None``: the one of :meth:`set_desired`)."""

    def predict_pose_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 7) poses of N pairs."""

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 4, 4) ``T_c_cs`` of N pairs."""



def load_checkpoint(path: str | os.PathLike, map_location: Any = "cpu") -> dict[str, Any]:
    """Read a training checkpoint; a clear :class:`VSLightningError` if it is missing or
    not one of ours."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise VSLightningError(
            f"checkpoint {str(path)!r} not found; train one with `python train.py` "
            "(it writes <run_dir>/checkpoints/best.ckpt) or pass an existing .ckpt path"
        )
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=True)
    except Exception:
        try:  # our own checkpoints may carry non-tensor objects (loop/callback state)
            ckpt = torch.load(p, map_location=map_location, weights_only=False)
        except Exception as exc:
            raise VSLightningError(f"checkpoint {str(path)!r} cannot be read: {exc}") from exc
    hp = ckpt.get("hyper_parameters") if isinstance(ckpt, dict) else None
    if not isinstance(hp, Mapping) or "net" not in hp or "state_dict" not in ckpt:
        raise VSLightningError(
            f"checkpoint {str(path)!r} is not a vs_lightning PoseRegressor checkpoint "
            "(no hyper_parameters.net / state_dict)"
        )
    return ckpt


def build_net_from_hparams(hparams: Mapping[str, Any]) -> nn.Module:
    return build_net(hparams["net"])


class PoseEstimator:
    """Relative pose of the desired camera in the current camera, from two RGB images, on the
    eager PyTorch network (a :class:`RelativePoseEstimator`).

    ``predict(current_rgb, desired_rgb) -> T_c_cs`` (4×4 float64): both uint8 H×W×3
    RGB, any size (resized to the training ``image_size``); batches go through the network at once.
    """

    def __init__(
        self,
        net: nn.Module,
        image_size: Sequence[int],
        mean: Sequence[float] | None = None,
        device: str | torch.device = "cpu",
        hparams: Mapping[str, Any] | None = None,
    ) -> None:
        from vs_lightning.preprocess import FLOWNET_MEAN_RGB

        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.mean = tuple(float(m) for m in (mean if mean is not None else FLOWNET_MEAN_RGB))
        self.hparams = dict(hparams or {})
        self._desired_rgb: np.ndarray | None = None
        self._solver: dict[str, Any] | None = None

    @property
    def split(self) -> bool:
        """Whether the network solves its pose from maps (the rigid network): :meth:`maps` exists."""
        return all(hasattr(self.net, a) for a in ("encode", "maps_from", "grid_uv", "focal"))

    @property
    def solver(self) -> dict[str, Any]:
        """The rigid solve's settings (:func:`~vs_lightning.models.rigid_solve.solver_settings`; split networks)."""
        from vs_lightning.models.rigid_solve import solver_settings

        if self._solver is None:
            self._solver = solver_settings(self.net)
        return self._solver

    # ------------------------------------------------------------------ the network's maps (the CNN pipeline's backend)
    def input(self, rgb: np.ndarray, what: str) -> np.ndarray:
        """uint8 H×W×3 RGB → the network input ``(1, 3, H, W)`` float32 (``what`` names it in an error)."""
        return self.preprocess(rgb, what).numpy()[None]

    @torch.inference_mode()
    def encode(self, x: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """The encoder's features ``(conv2, conv3)`` of a network input ``(1, 3, H, W)`` (split networks)."""
        return self.net.encode(torch.from_numpy(np.ascontiguousarray(x, np.float32)).to(self.device))

    @torch.inference_mode()
    def maps(self, x: np.ndarray, desired_features) -> list[np.ndarray]:
        """``[flow, inv_depth, confidence]``, each ``(B, ·, h, w)`` float32 numpy, of the current input
        ``x`` ``(1, 3, H, W)`` against the desired image's :meth:`encode` — the ONNX matcher's outputs
        (rows (current, desired) and, from a symmetric network, (desired, current))."""
        c2, c3 = self.encode(x)
        d2, d3 = desired_features
        if self.net.symmetric:
            flows, rho, conf = self.net.maps_from(torch.cat([c2, d2]), torch.cat([c3, d3]), torch.cat([d2, c2]),
                                                  torch.cat([d3, c3]))
        else:
            flows, rho, conf = self.net.maps_from(c2, c3, d2, d3)
        return [t.float().cpu().numpy() for t in (flows[0], rho, conf)]

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, device: str | torch.device = "cpu") -> "PoseEstimator":
        ckpt = load_checkpoint(path, map_location="cpu")
        hp = ckpt["hyper_parameters"]
        net = build_net_from_hparams(hp)
        state = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
        missing, unexpected = net.load_state_dict(state, strict=False)
        if missing or unexpected:
            raise VSLightningError(
                f"checkpoint {str(path)!r} does not match its own network config: "
                f"missing {list(missing)[:5]}, unexpected {list(unexpected)[:5]}"
            )
        return cls(net, hp["image_size"], hp.get("mean"), device=device, hparams=hp)

    # ------------------------------------------------------------------ inputs
    def _check_image(self, img: Any, what: str) -> np.ndarray:
        if not isinstance(img, np.ndarray):
            raise VSLightningError(f"{what}: expected a numpy uint8 H×W×3 RGB image, got {type(img).__name__}")
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
            raise VSLightningError(
                f"{what}: expected a uint8 H×W×3 RGB image, got dtype {img.dtype} shape {img.shape}"
            )
        return img

    def preprocess(self, rgb: np.ndarray, what: str = "image") -> torch.Tensor:
        """uint8 H×W×3 RGB -> 3×H×W float32, exactly as in training."""
        from vs_lightning.preprocess import preprocess_array

        return torch.from_numpy(preprocess_array(self._check_image(rgb, what), self.image_size, mean=self.mean))

    # ------------------------------------------------------------------ prediction
    @torch.inference_mode()
    def predict_pose_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 7) float64 ``[t (m), q wxyz unit, w >= 0]``."""
        if len(currents) != len(desireds):
            raise VSLightningError(
                f"predict_batch: {len(currents)} current images but {len(desireds)} desired images"
            )
        if len(currents) == 0:
            return np.zeros((0, 7))
        cur = torch.stack([self.preprocess(c, f"current[{i}]") for i, c in enumerate(currents)]).to(self.device)
        des = torch.stack([self.preprocess(d, f"desired[{i}]") for i, d in enumerate(desireds)]).to(self.device)
        pose = normalize_pose(self.net(cur, des).float())
        return pose.double().cpu().numpy()

    def predict_batch(self, currents: Sequence[np.ndarray], desireds: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 4, 4) float64 ``T_c_cs`` for N image pairs."""
        from vs_lightning.geometry import pose_to_matrix

        return np.asarray(pose_to_matrix(self.predict_pose_batch(currents, desireds)), dtype=np.float64)

    def set_desired(self, desired_rgb: np.ndarray) -> None:
        """Keep ``desired_rgb`` for :meth:`predict` / :meth:`predict_pose` calls without one (the
        eager network has no per-image encoder to run ahead: it is preprocessed per call)."""
        self._desired_rgb = self._check_image(desired_rgb, "desired")

    def _desired(self, desired_rgb: np.ndarray | None) -> np.ndarray:
        if desired_rgb is not None:
            return desired_rgb
        if self._desired_rgb is None:
            raise VSLightningError("PoseEstimator: pass desired_rgb or call set_desired(desired_rgb) first")
        return self._desired_rgb

    def predict_pose(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """(7,) float64 ``[t (m), q wxyz]``."""
        return self.predict_pose_batch([current_rgb], [self._desired(desired_rgb)])[0]

    def predict(self, current_rgb: np.ndarray, desired_rgb: np.ndarray | None = None) -> np.ndarray:
        """``T_c_cs`` (4×4 float64): the desired camera's pose in the current camera frame."""
        return self.predict_batch([current_rgb], [self._desired(desired_rgb)])[0]

    __call__ = predict
