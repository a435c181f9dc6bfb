"""Import FlowNetS weights (the widely used PyTorch port's checkpoint layout:
``{"arch": "flownets", "state_dict": {"conv1.0.weight": ..., ...}}``) into our
:class:`~vs_lightning.models.flownet.FlowNetS`.

Our module names are the port's, so the mapping is the identity after stripping a
wrapper prefix (``module.``, ``flownet.``, ``net.flownet.``). Keys whose shapes
differ (e.g. ``width != 1``) are reported and skipped, never crash the load; the
pose head is always trained from scratch.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vs_lightning.errors import VSLightningError

__all__ = ["TransferReport", "load_flownet_weights", "read_flownet_state_dict"]

log = logging.getLogger(__name__)

_PREFIXES = ("module.", "net.flownet.", "net.", "flownet.", "model.")


@dataclass
class TransferReport:
    path: str
    loaded: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    mismatched: list[tuple[str, tuple[int, ...], tuple[int, ...]]] = field(default_factory=list)

    def summary(self) -> str:
        lines = [
            f"FlowNetS transfer from {self.path}: loaded {len(self.loaded)} tensors, "
            f"missing {len(self.missing)}, unexpected {len(self.unexpected)}, "
            f"shape-mismatched {len(self.mismatched)}"
        ]
        if self.missing:
            lines.append("  missing (kept at init): " + ", ".join(self.missing))
        if self.unexpected:
            lines.append("  unexpected (ignored): " + ", ".join(self.unexpected))
        for key, src, dst in self.mismatched:
            lines.append(f"  shape mismatch (kept at init): {key}: checkpoint {src} vs model {dst}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "loaded": list(self.loaded),
            "missing": list(self.missing),
            "unexpected": list(self.unexpected),
            "mismatched": [[k, list(a), list(b)] for k, a, b in self.mismatched],
        }


def _strip(key: str) -> str:
    changed = True
    while changed:
        changed = False
        for p in _PREFIXES:
            if key.startswith(p):
                key, changed = key[len(p):], True
    return key


def read_flownet_state_dict(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a FlowNetS checkpoint (``state_dict`` entry or a bare state dict)."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise VSLightningError(f"model.pretrained={path}: no such file (expected a FlowNetS .pth/.pth.tar checkpoint)")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # old pickles with extra objects: the user named this file explicitly
        log.warning("weights_only load of %s failed (%s); retrying with weights_only=False", p, exc)
        try:
            obj = torch.load(p, map_location="cpu", weights_only=False)
        except Exception as exc2:
            raise VSLightningError(f"model.pretrained={path}: cannot be read as a torch checkpoint: {exc2}") from exc2
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not any(isinstance(v, torch.Tensor) for v in obj.values()):
        raise VSLightningError(
            f"model.pretrained={path}: expected a dict with a 'state_dict' of tensors "
            "(FlowNetS PyTorch-port layout)"
        )
    return {_strip(k): v for k, v in obj.items() if isinstance(v, torch.Tensor)}


def _flownet_of(net: nn.Module) -> nn.Module:
    from vs_lightning.models.flownet import FlowNetS

    if isinstance(net, FlowNetS):
        return net
    inner = getattr(net, "flownet", None)
    if isinstance(inner, FlowNetS):
        return inner
    raise VSLightningError(
        f"model.pretrained is set but the model is {type(net).__name__}: FlowNetS weights only "
        "transfer to the flownet models (model=flownet or model=flownet_small)"
    )


def load_flownet_weights(net: nn.Module, path: str | os.PathLike) -> TransferReport:
    """Copy matching tensors of the FlowNetS checkpoint at ``path`` into ``net``
    (a FlowNetS or a model with a ``.flownet``). Returns and logs the report."""
    target = _flownet_of(net)
    src = read_flownet_state_dict(path)
    own = target.state_dict()
    report = TransferReport(path=str(path))
    to_load: dict[str, torch.Tensor] = {}
    for key, value in src.items():
        if key not in own:
            report.unexpected.append(key)
        elif tuple(value.shape) != tuple(own[key].shape):
            report.mismatched.append((key, tuple(value.shape), tuple(own[key].shape)))
        else:
            to_load[key] = value.to(own[key].dtype)
            report.loaded.append(key)
    report.missing = [k for k in own if k not in src]
    target.load_state_dict(to_load, strict=False)
    text = report.summary()
    if report.mismatched or not report.loaded:
        log.warning(text)
    else:
        log.info(text)
    return report
