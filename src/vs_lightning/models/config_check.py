"""Up-front checks of a training config: a bad value fails before anything is written or loaded,
with a message naming the key (``loss.beta=-1: expected …``), not minutes into a run.

Only values whose meaning this project defines are checked; the rest (a trainer flag, a
scheduler argument) is left to the library that reads it.
"""
from __future__ import annotations

import math
from typing import Any
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from vs_lightning.errors import VSLightningError

#: smallest input side accepted (the FlowNetC family matches on a 1/8 grid: at least 2 cells)
MIN_IMAGE_SIDE = 16


def _get(cfg: DictConfig, key: str) -> Any:
    try:
        return OmegaConf.select(cfg, key, default=None, throw_on_missing=False)
    except Exception as exc:  # an interpolation that does not resolve
        raise VSLightningError(f"{key}: could not be resolved ({exc})") from None


def _number(cfg, key: str, *, low: float | None = None, strict: bool = False, allow_null: bool = True,
            integer: bool = False, what: str = "") -> None:
    value = _get(cfg, key)
    if value is None:
        if allow_null:
            return
        raise VSLightningError(f"{key} is required{': ' + what if what else ''}")
    bound = "" if low is None else f" {'>' if strict else '≥'} {low:g}"
    expected = f"expected {'an integer' if integer else 'a number'}{bound}{' (' + what + ')' if what else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value) if not integer else int(str(value))
        except (TypeError, ValueError):
            raise VSLightningError(f"{key}={value!r}: {expected}") from None
    if integer and float(value) != int(value):
        raise VSLightningError(f"{key}={value}: {expected}")
    if not math.isfinite(float(value)) or (low is not None and (value <= low if strict else value < low)):
        raise VSLightningError(f"{key}={value}: {expected}")


def check_train_config(cfg: DictConfig) -> None:
    """Raise :class:`VSLightningError` naming the first bad key of a ``conf/train.yaml`` config."""
    if "loss" in cfg and cfg.loss is not None and "beta" in cfg.loss:
        _number(cfg, "loss.beta", low=0, what="the weight of the rotation error; negative would maximise it")
    if "optim" in cfg and cfg.optim is not None:
        _number(cfg, "optim.lr", low=0, strict=True, allow_null=False, what="the learning rate")
        _number(cfg, "optim.weight_decay", low=0)
    if "data" in cfg and cfg.data is not None:
        _number(cfg, "data.batch_size", low=1, integer=True, allow_null=False)
        _number(cfg, "data.val_batch_size", low=1, integer=True)
        _number(cfg, "data.num_workers", low=0, integer=True)
        _number(cfg, "data.max_gap", low=1, integer=True)
        _number(cfg, "data.val_pairs", low=1, integer=True)
        _number(cfg, "data.pairs_per_epoch", low=1, integer=True)
        _number(cfg, "data.zero_motion_fraction", low=0, what="a fraction 0 ≤ f < 1")
        if (_get(cfg, "data.zero_motion_fraction") or 0) >= 1:
            raise VSLightningError(f"data.zero_motion_fraction={cfg.data.zero_motion_fraction}: expected 0 ≤ f < 1")
        _number(cfg, "data.shading_fraction", low=0, what="a fraction in [0, 1]")
        if (_get(cfg, "data.shading_fraction") or 0) > 1:
            raise VSLightningError(f"data.shading_fraction={cfg.data.shading_fraction}: expected a fraction in [0, 1]")
        size = _get(cfg, "data.image_size")
        if size is not None:
            size = list(size) if OmegaConf.is_list(size) or isinstance(size, (list, tuple)) else [size]
            if (len(size) != 2 or any(isinstance(v, bool) or not isinstance(v, int) for v in size)
                    or min(size) < MIN_IMAGE_SIDE):
                raise VSLightningError(f"data.image_size={size}: expected [H, W], two integers ≥ {MIN_IMAGE_SIDE} "
                                       "(e.g. [96, 128], or [384, 512] for the paper)")
    for key in ("model.flow_weight", "model.depth_weight"):
        _number(cfg, key, low=0)
    if "trainer" in cfg and cfg.trainer is not None:
        steps = _get(cfg, "trainer.max_steps")
        if steps is not None and steps != -1:
            _number(cfg, "trainer.max_steps", low=1, integer=True, what="or -1 for no step limit")
        _number(cfg, "trainer.gradient_clip_val", low=0, strict=True)
        _number(cfg, "trainer.accumulate_grad_batches", low=1, integer=True)
        interval = _get(cfg, "trainer.val_check_interval")
        if interval is not None:
            _number(cfg, "trainer.val_check_interval", low=0, strict=True)
    _number(cfg, "max_minutes", low=0, strict=True)
    _number(cfg, "threads", low=1, integer=True)
    init = _get(cfg, "init_weights")
    if init not in (None, ""):
        check_init_weights(str(init))


def check_init_weights(init: str) -> None:
    """``init_weights``: ``shipped`` or an existing file; else one error naming the setting."""
    if init != "shipped" and not Path(init).expanduser().is_file():
        raise VSLightningError(f"init_weights={init}: no such file (expected a .ckpt of train.py, a released .pt, "
                               "or init_weights=shipped)")
