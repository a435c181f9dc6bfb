"""Small helpers shared by the model modules (no Hydra/Lightning import)."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

#: model-config keys that configure training, not the network constructor (module and estimator share it)
NON_NET_KEYS = ("pretrained", "name", "flow_weight", "flow_scale_weights", "depth_weight")

__all__ = ["instantiate_target", "to_plain", "locate"]


def locate(path: str) -> Any:
    """Import ``"pkg.mod.Name"`` and return ``Name``."""
    module_name, _, attr = path.rpartition(".")
    if not module_name:
        raise ImportError(f"_target_={path!r}: expected a dotted path 'package.module.Name'")
    obj = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def to_plain(obj: Any) -> Any:
    """OmegaConf containers -> plain dicts/lists (resolved); other values unchanged."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf ships with hydra
        DictConfig = ListConfig = ()  # type: ignore[assignment]
    if DictConfig and isinstance(obj, (DictConfig, ListConfig)):
        return OmegaConf.to_container(obj, resolve=True)
    if isinstance(obj, Mapping):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_plain(v) for v in obj) if isinstance(obj, list) else [to_plain(v) for v in obj]
    return obj


def instantiate_target(cfg: Mapping, *args: Any, drop: tuple[str, ...] = (), **kwargs: Any) -> Any:
    """Build ``cfg["_target_"](*args, **cfg_kwargs, **kwargs)``.

    Hydra's private keys (``_target_``, ``_partial_``, ``_recursive_``, ``_convert_``)
    and the keys in ``drop`` are not passed on. Nested mappings are passed as plain
    dicts (not instantiated). Used instead of ``hydra.utils.instantiate`` so that
    loading a checkpoint for inference needs neither Hydra nor Lightning.
    """
    cfg = to_plain(cfg)
    if "_target_" not in cfg:
        raise KeyError(f"config has no _target_: {cfg}")
    target = locate(cfg["_target_"])
    params = {k: v for k, v in cfg.items() if not (k.startswith("_") and k.endswith("_")) and k not in drop}
    params.update(kwargs)
    return target(*args, **params)
