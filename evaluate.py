"""Servo benchmark entry point: `python evaluate.py scene=vssd/house` (see conf/evaluate.yaml)."""
import sys

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.evaluate import evaluate

    try:
        evaluate(cfg)
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
