"""Servo benchmark entry point: `python evaluate.py scene=vssd/house` (see conf/evaluate.yaml).

Thin entry point: the benchmark (:func:`vs_lightning.servo.benchmark.evaluate.evaluate`: episodes and
metrics), then its figures (:func:`vs_lightning.viz.benchmark.draw_figures`, ``outputs.*``).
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
from vs_lightning.servo.cnn import settings as _cnn_settings  # noqa: E402,F401 - stores controller/cnn_settings


@checks_config_groups(Path(__file__).resolve().parent / "conf")  # scene=vssd/castle: `error: …`, exit 2
@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
@exits_on_user_error  # our errors: `error: <message>`, exit 2 (VS_LIGHTNING_DEBUG=1 or debug=true: traceback)
def main(cfg: DictConfig):
    from vs_lightning.servo.benchmark.evaluate import evaluate
    from vs_lightning.viz.benchmark import draw_figures

    evaluate(cfg)
    draw_figures(cfg)


if __name__ == "__main__":
    main()
