"""Export a trained checkpoint to ONNX.

    python -m vs_lightning.export ckpt=outputs/train/checkpoints/best.ckpt [out=model.onnx] [opset=17]

The ONNX graph takes ``current`` and ``desired`` (N×3×H×W float32, preprocessed as in
training: resize to the checkpoint's ``image_size``, /255, minus FlowNet's mean; see
:meth:`vs_lightning.models.estimator.PoseEstimator.preprocess`) and returns ``pose``
(N×7 ``[t (m), unit q wxyz, w >= 0]``). The batch dimension is dynamic. The export
is checked against PyTorch with onnxruntime when it is installed (``check=false`` skips).
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vs_lightning.errors import VSLightningError
from vs_lightning.models.head import normalize_pose

__all__ = ["PoseExportWrapper", "export_onnx", "main"]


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


def _parse(argv: list[str]) -> dict[str, str]:
    args: dict[str, str] = {}
    for a in argv:
        if "=" not in a:
            raise VSLightningError(f"argument {a!r}: expected key=value (ckpt=PATH [out=PATH] [opset=N] [check=true])")
        k, v = a.split("=", 1)
        args[k.lstrip("-").strip()] = v.strip()
    return args


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = _parse(argv)
        if "ckpt" not in args:
            raise VSLightningError("ckpt=PATH is required: python -m vs_lightning.export ckpt=PATH [out=PATH]")
        unknown = set(args) - {"ckpt", "out", "opset", "check", "atol"}
        if unknown:
            raise VSLightningError(f"unknown argument(s) {sorted(unknown)}; expected ckpt, out, opset, check, atol")
        info = export_onnx(
            args["ckpt"],
            args.get("out") or None,
            opset=int(args.get("opset", 17)),
            check=args.get("check", "true").lower() not in ("0", "false", "no"),
            atol=float(args.get("atol", 1e-4)),
        )
    except Exception as exc:  # ours: one line, exit 2 (see vs_lightning.cli); others: traceback
        from vs_lightning.cli import status_or_raise

        return status_or_raise(exc)
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
