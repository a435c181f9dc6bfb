"""Export a trained checkpoint to ONNX (a structured Hydra app: :class:`ExportConfig`).

    python -m vs_lightning.export ckpt=outputs/train/checkpoints/best.ckpt [out=model.onnx] [opset=17]

The ONNX graph takes ``current`` and ``desired`` (N×3×H×W float32, preprocessed as in
training: resize to the checkpoint's ``image_size``, /255, minus FlowNet's mean; see
:meth:`vs_lightning.models.estimator.PoseEstimator.preprocess`) and returns ``pose``
(N×7 ``[t (m), unit q wxyz, w >= 0]``). The batch dimension is dynamic. The export
is checked against PyTorch with onnxruntime when it is installed (``check=false`` skips).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import torch

from vs_lightning.cli import structured_app
from vs_lightning.errors import VSLightningError
from vs_lightning.models.onnx_export import PoseExportWrapper, check_outputs, export_graph, inference_form

__all__ = ["PoseExportWrapper", "export_onnx", "export_from_config", "main"]


def export_onnx(
    ckpt: str | Path,
    out: str | Path | None = None,
    opset: int = 17,
    check: bool = True,
    atol: float = 1e-4,
) -> dict[str, Any]:
    """Write the ONNX model; returns ``{"out", "image_size", "max_abs_diff"}``. With ``check``,
    the graph is written only if its poses on random inputs are within ``atol`` of PyTorch's."""
    from vs_lightning.models.estimator import PoseEstimator

    est = PoseEstimator.from_checkpoint(ckpt, device="cpu")
    out = Path(out) if out else Path(ckpt).with_suffix(".onnx")
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = est.image_size
    eager = PoseExportWrapper(est.net).eval()
    model = PoseExportWrapper(inference_form(est.net, (h, w))).eval()  # the graph's form, checked against eager
    gen = torch.Generator().manual_seed(0)
    example = (torch.randn(2, 3, h, w, generator=gen), torch.randn(2, 3, h, w, generator=gen))
    tmp = export_graph(model, example, ["current", "desired"], ["pose"], out, opset=opset)
    info: dict[str, Any] = {"out": str(out), "image_size": [h, w], "max_abs_diff": None}
    if check:
        try:
            import onnxruntime as ort
        except ImportError:  # pragma: no cover
            os.replace(tmp, out)
            return info
        sess = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
        x = (torch.randn(3, 3, h, w, generator=gen), torch.randn(3, 3, h, w, generator=gen))
        with torch.no_grad():
            ref = eager(*x).numpy()
        got = sess.run(["pose"], {"current": x[0].numpy(), "desired": x[1].numpy()})[0]
        ok, diff = check_outputs(got, ref, atol)
        info["max_abs_diff"] = diff
        if not ok:
            tmp.unlink(missing_ok=True)
            raise VSLightningError(f"ONNX export {out}: outputs differ from PyTorch by {diff:.2e} (> {atol:g})")
    os.replace(tmp, out)
    return info


@dataclass
class ExportConfig:
    """``python -m vs_lightning.export ckpt=PATH [out=PATH] [opset=17] [check=true] [atol=1e-4]``"""

    ckpt: Optional[str] = None  # the checkpoint (required)
    out: Optional[str] = None  # the .onnx file; None: the checkpoint's path with .onnx
    opset: int = 17
    check: bool = True  # compare with PyTorch on random inputs through onnxruntime (when installed)
    atol: float = 1e-4  # largest |onnx − torch| pose difference the check accepts
    debug: bool = False  # our errors with their traceback too


def export_from_config(cfg: Any) -> dict[str, Any]:
    """:func:`export_onnx` with the settings of :class:`ExportConfig`; prints and returns its result."""
    if not cfg.ckpt:
        raise VSLightningError("ckpt=PATH is required: python -m vs_lightning.export ckpt=PATH [out=PATH]")
    info = export_onnx(str(cfg.ckpt), str(cfg.out) if cfg.out else None, opset=int(cfg.opset),
                       check=bool(cfg.check), atol=float(cfg.atol))
    print(json.dumps(info))
    return info


main = structured_app("export", ExportConfig)(export_from_config)


if __name__ == "__main__":
    main()
