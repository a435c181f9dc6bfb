"""Small helpers shared by the model modules: plain configs and building a network from one."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: model-config keys that configure training, not the network constructor (module and estimator share it)
NON_NET_KEYS = ("pretrained", "name", "flow_weight", "flow_scale_weights", "depth_weight")

#: options measured and not adopted (docs/history.md), with the value that made each a no-op: a
#: checkpoint that recorded them at that value (the shipped one) loads; another is refused
REMOVED_AT = {"refine_iterations": 0, "robust_px": 0.0, "confidence_weight": 0.0}

__all__ = ["NON_NET_KEYS", "REMOVED_AT", "build_net", "instantiate_plain", "to_plain"]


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


def instantiate_plain(cfg: Mapping, *args: Any) -> Any:
    """``cfg["_target_"](*args, **rest of cfg)`` by :func:`hydra.utils.instantiate`, called at
    once (a ``_partial_: true`` in the config is overridden: ``args`` supply what it left out)
    and with nested mappings/lists passed as plain dicts/lists, not instantiated."""
    from hydra.utils import instantiate

    return instantiate(cfg, *args, _partial_=False, _recursive_=False, _convert_="all")


def build_net(net_cfg: Mapping) -> Any:
    """The network of a model config (``cfg.model`` or a checkpoint's ``hyper_parameters["net"]``),
    without the training-only keys :data:`NON_NET_KEYS` and the removed options of
    :data:`REMOVED_AT` (at their no-op value; another value is an error naming the option)."""
    from vs_lightning.errors import VSLightningError

    cfg = to_plain(net_cfg)
    for key, off in REMOVED_AT.items():
        if key in cfg and cfg[key] != off:
            raise VSLightningError(f"model.{key}={cfg[key]!r}: this option was measured, not adopted and removed "
                                   f"(docs/history.md; its code is in git at c0743e2); a network trained with it "
                                   "needs that version")
    return instantiate_plain({k: v for k, v in cfg.items() if k not in NON_NET_KEYS and k not in REMOVED_AT})
