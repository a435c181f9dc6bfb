"""Train the pose regressor: ``python train.py [overrides]`` (see conf/train.yaml).

Thin entry point: Hydra composes conf/train.yaml, everything else happens in
:func:`vs_lightning.models.training.train`; its data step is
:func:`vs_lightning.data.render.ensure_training_data` (a missing default data set is rendered first).
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

try:  # an installed package (pip install -e .) is preferred; a plain checkout works too
    import vs_lightning  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))

from vs_lightning.cli import checks_config_groups, exits_on_user_error  # noqa: E402


@checks_config_groups(Path(__file__).resolve().parent / "conf")  # scene=vssd/castle: `error: …`, exit 2
@hydra.main(version_base="1.3", config_path="conf", config_name="train")
@exits_on_user_error  # our errors: `error: <message>`, exit 2 (VS_LIGHTNING_DEBUG=1 or debug=true: traceback)
def main(cfg: DictConfig) -> float | None:
    from vs_lightning.data.render import ensure_training_data
    from vs_lightning.models.training import train

    return train(cfg, prepare_data=ensure_training_data)


if __name__ == "__main__":
    main()
