# ONNX export of a trained checkpoint (src/vs_lightning/export.py): one graph, inputs `current`
# and `desired` (N×3×H×W, preprocessed as in training), output `pose` (N×7 [t (m), unit q wxyz]).
#
#   python -m vs_lightning.export ckpt=outputs/train/checkpoints/best.ckpt
#   python -m vs_lightning.export ckpt=run/checkpoints/last.ckpt out=model.onnx opset=18 check=false
#
# Prints {"out", "image_size", "max_abs_diff"} as one JSON line. The servo's own graphs (split
# encoder/matcher) are exported on first use by vs_lightning.models.onnx_estimator, not here.
defaults:
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none

ckpt: null      # the checkpoint (required)
out: null       # the .onnx file; null: the checkpoint's path with .onnx
opset: 17       # ONNX opset
check: true     # compare with PyTorch on random inputs through onnxruntime (when installed)
atol: 1.0e-4    # largest |onnx − torch| pose difference the check accepts
# true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
debug: false

hydra:
  run:
    dir: .          # nothing is written there (no logs, no .hydra/)
  output_subdir: null
  job:
    chdir: false
