"""Estimator contraction diagnostic: ``python diagnose.py [ckpt=PATH] [estimator=cnn|oracle|zero]``
(see conf/diagnose.yaml). A fast proxy for servo success: per displacement size, how large the
estimate's error is relative to the true error (< 1: PBVS shrinks it), on held-out VSSD views.

Thin entry point: the diagnostic (:func:`vs_lightning.servo.contraction.diagnose`: estimates,
tables, ``contraction.json``), then its figure (:func:`vs_lightning.viz.contraction.contraction_figure`).
"""
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

try:  # an installed package (pip install -e .) is preferred; a plain checkout works too
    import vs_lightning  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))

from vs_lightning.cli import checks_config_groups, exits_on_user_error  # noqa: E402
from vs_lightning.servo.cnn import settings as _cnn_settings  # noqa: E402,F401 - stores cnn/photometric, ...


@checks_config_groups(Path(__file__).resolve().parent / "conf")  # scene=vssd/castle: `error: …`, exit 2
@hydra.main(version_base="1.3", config_path="conf", config_name="diagnose")
@exits_on_user_error  # our errors: `error: <message>`, exit 2 (VS_LIGHTNING_DEBUG=1 or debug=true: traceback)
def main(cfg: DictConfig):
    from vs_lightning.servo.contraction import diagnose
    from vs_lightning.viz.contraction import contraction_figure

    contraction_figure(diagnose(cfg), Path(cfg.out_dir) / "contraction.png")


if __name__ == "__main__":
    main()
