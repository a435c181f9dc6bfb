"""The model that ships with the package, and how a checkpoint becomes one.

``vs_lightning/weights/cpu_long.pt`` holds the network weights of an ``experiment=cpu_long``
training run (no optimiser state) plus the hyper-parameters that rebuild the network, in the
checkpoint layout :class:`~vs_lightning.models.estimator.PoseEstimator` reads. Its model card
(``MODEL_CARD.md`` beside it) records the command, the data, the date, the contraction table and
the servo table.

    python -m vs_lightning.models.release ckpt=outputs/cpu_long/checkpoints/last.ckpt \\
        [out=src/vs_lightning/weights/cpu_long.pt]

:func:`resolve_checkpoint` is how the servo controller and the diagnostic pick a network: the
pipeline's ``outputs/train/checkpoints/best.ckpt`` when it exists and the shipped model otherwise
(``ckpt=auto``, the controller's default), or exactly the checkpoint named, and it says which.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from vs_lightning.cli import MISSING, structured_app
from vs_lightning.errors import VSLightningError

__all__ = ["SHIPPED_WEIGHTS", "resolve_checkpoint", "export_weights", "main"]

#: the shipped model (weights only, ≤ 16 MB)
SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "cpu_long.pt"

# training-only hyper-parameters that need not travel with the weights
_DROP_HPARAMS = ("optimizer", "scheduler", "loss")


def resolve_checkpoint(ckpt: str | os.PathLike | None, default: str | os.PathLike | None = None,
                       announce: bool = True) -> tuple[Path, str]:
    """Which network to load: ``(path, source)``.

    - ``ckpt="shipped"``: the shipped model (source ``"shipped"``);
    - ``ckpt="auto"`` or ``None``: ``default`` (the pipeline's checkpoint) when it is a file
      (source ``"checkpoint"``), else the shipped model;
    - any other value is a path that must exist — a mistyped path is an error, never silently
      another model.

    Prints one line saying which (stderr) when ``announce``. A clear :class:`VSLightningError`
    when the choice does not exist."""
    hint = ("Train one with `python train.py` (or `dvc repro train`; the pipeline writes "
            "outputs/train/checkpoints/best.ckpt), or pass an existing .ckpt path")

    def shipped(reason: str) -> tuple[Path, str]:
        if not SHIPPED_WEIGHTS.is_file():
            raise VSLightningError(f"{reason}, and the shipped model {SHIPPED_WEIGHTS} is not installed: "
                                   f"checkpoint not found. {hint}")
        if announce:
            print(f"cnn: {reason}; using the shipped model {SHIPPED_WEIGHTS} "
                  f"(model card: {SHIPPED_WEIGHTS.parent / 'MODEL_CARD.md'})", file=sys.stderr)
        return SHIPPED_WEIGHTS, "shipped"

    key = None if ckpt is None else str(ckpt)
    if key == "shipped":
        return shipped("ckpt=shipped")
    if key in (None, "", "auto"):
        if default is not None and Path(str(default)).expanduser().is_file():
            p = Path(str(default)).expanduser()
            if announce:
                print(f"cnn: the pipeline's checkpoint {p}", file=sys.stderr)
            return p, "checkpoint"
        return shipped(f"no pipeline checkpoint at {default}")
    p = Path(key).expanduser()
    if not p.is_file():
        raise VSLightningError(f"{key!r}: checkpoint not found. {hint} (or ckpt=shipped / ckpt=auto)")
    if announce:
        print(f"cnn: checkpoint {p}", file=sys.stderr)
    return p, "checkpoint"


def export_weights(ckpt: str | os.PathLike, out: str | os.PathLike = SHIPPED_WEIGHTS) -> Path:
    """Write the network weights and the hyper-parameters that rebuild it (no optimiser or
    loop state) from a training checkpoint to ``out``; the estimator loads it like a checkpoint.
    Written to a temporary file and renamed, so a failure never leaves a half-written model."""
    import torch

    from vs_lightning.models.estimator import load_checkpoint

    src = load_checkpoint(ckpt)
    hp = {k: v for k, v in dict(src["hyper_parameters"]).items() if k not in _DROP_HPARAMS}
    state = {k: v.detach().clone() for k, v in src["state_dict"].items() if k.startswith("net.")}
    meta = {"source_checkpoint": str(ckpt), "global_step": int(src.get("global_step", -1))}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    torch.save({"hyper_parameters": hp, "state_dict": state, "release": meta}, tmp)
    os.replace(tmp, out)
    return out


@dataclass
class ReleaseConfig:
    """``python -m vs_lightning.models.release ckpt=PATH [out=PATH]``"""

    ckpt: str = MISSING  # a training checkpoint (.ckpt)
    out: str = str(SHIPPED_WEIGHTS)  # the weights file to write (default: the shipped model)
    debug: bool = False


@structured_app("release", ReleaseConfig)
def main(cfg: ReleaseConfig) -> None:
    out = export_weights(cfg.ckpt, cfg.out)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
