"""Estimator contraction diagnostic: ``python diagnose.py [ckpt=PATH] [estimator=cnn|oracle|zero]``
(see conf/diagnose.yaml). A fast proxy for servo success: per displacement size, how large the
estimate's error is relative to the true error (< 1: PBVS shrinks it), on held-out VSSD views.

Thin entry point: everything happens in :func:`vs_lightning.servo.contraction.diagnose`.
"""
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

try:  # an installed package (pip install -e .) is preferred; a plain checkout works too
    import vs_lightning  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))


@hydra.main(version_base="1.3", config_path="conf", config_name="diagnose")
def main(cfg: DictConfig) -> None:
    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.contraction import diagnose

    try:
        diagnose(cfg)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
