"""Export a trained checkpoint to ONNX (a Hydra app; settings in ``conf/export.yaml``).

    python -m vs_lightning.export ckpt=outputs/train/checkpoints/best.ckpt [out=model.onnx] [opset=17]

The ONNX graph takes ``current`` and ``desired`` (N×3×H×W float32, preprocessed as in
training: resize to the checkpoint's ``image_size``, /255, minus FlowNet's mean; see
:meth:`vs_lightning.models.estimator.PoseEstimator.preprocess`) and returns ``pose``
(N×7 ``[t (m), unit q wxyz, w >= 0]``). The batch dimension is dynamic. The export
is checked against PyTorch with onnxruntime when it is installed (``check=false`` skips).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig
from torch import nn

from vs_lightning.cli import exits_on_user_error
from vs_lightning.errors import VSLightningError
from vs_lightning.models.head import normalize_pose

__all__ = ["PoseExportWrapper", "export_onnx", "export_from_config", "main"]


class PoseExportWrapper(nn.Module):
    """net + quaternion normalisation (what inference uses)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        return normalize_pose(self.net(current, desired))


def export_onnx(
    ckpt: str | Path,
    out: str | Path | None = None,
    opset: int = 17,
    check: bool = True,
    atol: float = 1e-4,
) -> dict[str, Any]:
    """Write the ONNX model; returns ``{"out", "image_size", "max_abs_diff"}``."""
    from vs_lightning.models.estimator import PoseEstimator

    est = PoseEstimator.from_checkpoint(ckpt, device="cpu")
    out = Path(out) if out else Path(ckpt).with_suffix(".onnx")
    out.parent.mkdir(parents=True, exist_ok=True)
    model = PoseExportWrapper(est.net).eval()
    h, w = est.image_size
    gen = torch.Generator().manual_seed(0)
    example = (torch.randn(2, 3, h, w, generator=gen), torch.randn(2, 3, h, w, generator=gen))
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TracerWarnings on shape checks (shapes are fixed but N)
        torch.onnx.export(
            model,
            example,
            str(out),
            input_names=["current", "desired"],
            output_names=["pose"],
            dynamic_axes={"current": {0: "batch"}, "desired": {0: "batch"}, "pose": {0: "batch"}},
            opset_version=int(opset),
            dynamo=False,
        )
    info: dict[str, Any] = {"out": str(out), "image_size": [h, w], "max_abs_diff": None}
    if check:
        try:
            import onnxruntime as ort
        except ImportError:  # pragma: no cover
            return info
        sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
        x = (torch.randn(3, 3, h, w, generator=gen), torch.randn(3, 3, h, w, generator=gen))
        with torch.no_grad():
            ref = model(*x).numpy()
        got = sess.run(["pose"], {"current": x[0].numpy(), "desired": x[1].numpy()})[0]
        diff = float(abs(got - ref).max())
        info["max_abs_diff"] = diff
        if not diff <= atol:
            raise VSLightningError(f"ONNX export {out}: outputs differ from PyTorch by {diff:.2e} (> {atol:g})")
    return info


def export_from_config(cfg: DictConfig) -> dict[str, Any]:
    """:func:`export_onnx` with the settings of ``conf/export.yaml``; prints and returns its result."""
    if not cfg.get("ckpt"):
        raise VSLightningError("ckpt=PATH is required: python -m vs_lightning.export ckpt=PATH [out=PATH]")
    if not isinstance(cfg.check, (bool, int)):
        raise VSLightningError(f"check={cfg.check!r}: expected true or false")
    info = export_onnx(str(cfg.ckpt), str(cfg.out) if cfg.get("out") else None, opset=int(cfg.opset),
                       check=bool(cfg.check), atol=float(cfg.atol))
    print(json.dumps(info))
    return info


@hydra.main(version_base="1.3", config_path="../../conf", config_name="export")
@exits_on_user_error  # our errors: `error: <message>`, exit 2 (VS_LIGHTNING_DEBUG=1 or debug=true: traceback)
def main(cfg: DictConfig) -> None:
    export_from_config(cfg)


if __name__ == "__main__":
    main()
