"""Export to ONNX and check against PyTorch: the one path both ONNX products take.

``python -m vs_lightning.export`` (one graph ``(current, desired) -> pose``, for other runtimes)
and the servo graphs of :func:`vs_lightning.models.onnx_estimator.export_servo_graphs` (encoder +
matcher, or the same one graph) are written by :func:`export_graph` and accepted by
:func:`check_outputs`. Imports torch: only an export loads this module.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from vs_lightning.models.head import normalize_pose

__all__ = ["PoseExportWrapper", "export_graph", "check_outputs", "inference_form"]


def inference_form(net: nn.Module, image_size: Sequence[int]) -> nn.Module:
    """A copy of ``net`` for ``image_size (H, W)`` inputs that ONNX Runtime runs faster and that
    computes the same up to float rounding (the export's check compares it with ``net``): every
    :class:`~vs_lightning.models.photometric.LocalContrastNorm` becomes its
    :meth:`~vs_lightning.models.photometric.LocalContrastNorm.matrix_form`."""
    import copy

    from vs_lightning.models.photometric import LocalContrastNorm

    net = copy.deepcopy(net)
    h, w = (int(v) for v in image_size)
    for module in list(net.modules()):
        for child_name, child in list(module.named_children()):
            if isinstance(child, LocalContrastNorm):
                setattr(module, child_name, child.matrix_form(h, w))
    return net


class PoseExportWrapper(nn.Module):
    """net + quaternion normalisation: ``(current, desired) (N, 3, H, W) -> pose (N, 7)``
    ``[t (m), unit q wxyz, w >= 0]``, what inference returns."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        return normalize_pose(self.net(current, desired))


def export_graph(module: nn.Module, args: tuple, input_names: Sequence[str], output_names: Sequence[str],
                 path: str | os.PathLike, opset: int = 17, dynamic_batch: bool = True) -> Path:
    """Trace ``module`` on ``args`` into an ONNX graph next to ``path``, under a temporary name of
    this process (two exports may race); returns that name. The caller renames it to ``path``
    once :func:`check_outputs` accepted it, so a failed export never leaves a graph that loads.
    ``dynamic_batch``: the first axis of every input and output is dynamic."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    names = list(input_names) + list(output_names)
    dyn = {n: {0: "batch"} for n in names} if dynamic_batch else None
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TracerWarnings on the (fixed) shape checks
        torch.onnx.export(module.eval(), args, str(tmp), input_names=list(input_names), output_names=list(output_names),
                          dynamic_axes=dyn, opset_version=int(opset), dynamo=False)
    return tmp


def check_outputs(got: np.ndarray, ref: np.ndarray, atol: float, rtol: float = 0.0) -> tuple[bool, float]:
    """``(accepted, max |got − ref|)``: ONNX Runtime's outputs ``got`` against PyTorch's ``ref``,
    accepted when ``|got − ref| ≤ atol + rtol·|ref|`` everywhere (numpy.allclose's test)."""
    got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
    diff = float(np.abs(got - ref).max())
    return bool(np.all(np.abs(got - ref) <= atol + rtol * np.abs(ref))), diff
