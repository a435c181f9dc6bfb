"""The CNN controller's settings: one dataclass, the one source of every default.

``controller=cnn`` (``conf/controller/cnn.yaml``) takes its fields from :class:`CNNSettings`,
stored in Hydra's ConfigStore as ``controller/cnn_settings`` when this module is imported (the
entry points and ``tests/conftest.py`` import it); the yaml adds only the pipeline checkpoint's
path. ``CNNController(**settings)`` in Python, the live loop, the on-policy renderer, the
contraction diagnostic and the benchmarks build the same object from the same defaults. A
stage's settings are that stage's own dataclass fields (:class:`~vs_lightning.models.direct.DirectRefiner`,
:class:`~vs_lightning.servo.cnn.tracking.TrackingSchedule`,
:class:`~vs_lightning.servo.cnn.keyframes.KeyframeDepth`), so a setting that exists changes
what runs. Unknown keys and wrong types are refused by OmegaConf (one error naming the key).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

from vs_lightning.errors import VSLightningError
from vs_lightning.models.direct import DirectRefiner
from vs_lightning.servo.cnn.keyframes import KeyframeDepth
from vs_lightning.servo.cnn.tracking import TrackingSchedule

__all__ = ["CNNSettings", "cnn_settings", "register_cnn_settings"]


@dataclass
class CNNSettings:
    """``controller=cnn``. ``ckpt``: a checkpoint path, ``shipped`` (the model in
    ``vs_lightning/weights``, MODEL_CARD.md) or ``auto`` (``pipeline_ckpt`` when it exists, else
    the shipped model). ``backend``: ``onnx`` | ``onnx_int8`` | ``torch``
    (:mod:`vs_lightning.servo.cnn.network`); ``device``: the torch backend's; ``threads``: one
    inference's CPU threads. ``gain``: the PBVS law's λ; the stop rule: the estimate below
    ``stop_translation_m`` and ``stop_rotation_deg`` for ``stop_patience`` iterations in a row
    (chosen on training-family runs: docs/model.md#the-pbvs-law-and-the-stop-rule-stage-5); each step saturated at ``max_step_m`` and
    ``max_step_deg``. ``photometric``: the direct refinement (``iterations: 0`` turns it off, and
    the tracked steps with it); ``tracking``: the tracked steps near the goal; ``keyframe_depth``:
    the inverse depth rescaled from the loop's own baseline (``enabled: false`` turns it off)."""
    _target_: str = "vs_lightning.servo.cnn.CNNController"
    name: str = "cnn"
    ckpt: str = "auto"
    pipeline_ckpt: Optional[str] = None
    backend: str = "onnx"
    device: str = "cpu"
    threads: int = 1
    gain: float = 0.25
    stop_translation_m: float = 0.001
    stop_rotation_deg: float = 0.3
    stop_patience: int = 8
    max_step_m: float = 0.05
    max_step_deg: float = 5.0
    photometric: DirectRefiner = field(default_factory=DirectRefiner)
    tracking: TrackingSchedule = field(default_factory=TrackingSchedule)
    keyframe_depth: KeyframeDepth = field(default_factory=KeyframeDepth)


def cnn_settings(*layers: CNNSettings | Mapping[str, Any] | None, where: str = "controller") -> CNNSettings:
    """:class:`CNNSettings`'s defaults with ``layers`` merged in turn (each a :class:`CNNSettings` or
    a mapping of its fields, nested groups as mappings; ``_target_`` and ``name`` ignored), checked:
    an unknown key, a wrong type or a value a stage refuses is one
    :class:`~vs_lightning.errors.VSLightningError` naming ``where.KEY``."""
    import dataclasses

    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    def plain(layer):
        given = dataclasses.asdict(layer) if dataclasses.is_dataclass(layer) else dict(layer or {})
        return OmegaConf.create({k: v for k, v in given.items() if k not in ("_target_", "name")})

    try:
        merged = OmegaConf.merge(OmegaConf.structured(CNNSettings), *(plain(layer) for layer in layers))
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        msg = str(exc).splitlines()[0]
        raise VSLightningError(f"{where}.{key}: {msg}" if key else f"{where}: {msg}") from None
    except ValueError as exc:  # a stage's own check (e.g. DirectRefiner's)
        raise VSLightningError(f"{where}: {exc}") from None


def register_cnn_settings() -> None:
    """Store :class:`CNNSettings` in Hydra's ConfigStore as ``controller/cnn_settings`` (what
    ``conf/controller/cnn.yaml``'s defaults list names), and its refinement and keyframe settings
    as ``cnn/photometric`` and ``cnn/keyframe_depth`` (``conf/diagnose.yaml``'s)."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(group="controller", name="cnn_settings", node=CNNSettings)
    # two of its groups on their own, for the contraction diagnostic's conf/diagnose.yaml
    store.store(group="cnn", name="photometric", node=DirectRefiner)
    store.store(group="cnn", name="keyframe_depth", node=KeyframeDepth)


register_cnn_settings()
