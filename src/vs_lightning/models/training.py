"""``train(cfg)``: what ``python train.py`` runs (lightning-hydra-template style).

The entry point only composes the config; everything else is here so that tests
and notebooks can call it with a config from ``hydra.compose``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig, OmegaConf

from vs_lightning.errors import VSLightningError

__all__ = ["train", "build_model", "build_callbacks", "build_loggers", "resolve_ckpt_path", "output_dir"]

log = logging.getLogger(__name__)


def output_dir(cfg: DictConfig) -> Path:
    """The run directory (``paths.output_dir``, which is Hydra's run dir by default)."""
    try:
        out = cfg.paths.output_dir
    except Exception as exc:  # ${hydra:...} outside a Hydra app
        raise VSLightningError(
            "paths.output_dir cannot be resolved outside a Hydra run; set paths.output_dir=DIR"
        ) from exc
    return Path(str(out))


def build_model(cfg: DictConfig):
    """PoseRegressor from ``cfg.model``, ``cfg.loss``, ``cfg.optim``, ``cfg.scheduler``
    (and ``cfg.data.image_size``); applies ``model.pretrained`` if set."""
    from vs_lightning.models.module import PoseRegressor

    image_size = cfg.model.get("image_size", None)
    if image_size is None and "data" in cfg:
        image_size = cfg.data.get("image_size", None)
    model = PoseRegressor(
        net=cfg.model,
        loss=cfg.get("loss"),
        optimizer=cfg.get("optim"),
        scheduler=cfg.get("scheduler"),
        image_size=image_size,
    )
    pretrained = cfg.model.get("pretrained", None)
    if pretrained:
        from vs_lightning.models.transfer import load_flownet_weights

        report = load_flownet_weights(model.net, pretrained)
        model.transfer_report = report.as_dict()
    init = cfg.get("init_weights", None)
    if init:
        model.init_report = load_init_weights(model, str(init))
    return model


def load_init_weights(model, init: str) -> dict[str, Any]:
    """Start ``model``'s network from the weights of a checkpoint of the same network
    (``init_weights``: a ``.ckpt`` of ``train.py``, a released ``.pt``, or ``shipped``); the
    optimiser, schedule and step count start fresh (a warm restart, unlike ``ckpt_path``).

    Raises :class:`VSLightningError` naming the setting when the file is missing, not ours, or
    holds another network (the difference in its ``net`` config is shown)."""
    from vs_lightning.models.estimator import load_checkpoint
    from vs_lightning.models.release import SHIPPED_WEIGHTS

    from vs_lightning.models.config_check import check_init_weights

    check_init_weights(init)
    path = SHIPPED_WEIGHTS if init == "shipped" else Path(init).expanduser()
    try:
        ckpt = load_checkpoint(path)
    except VSLightningError as exc:
        raise VSLightningError(f"init_weights={init}: {exc}") from exc
    state = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    try:
        model.net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        own, theirs = dict(model.hparams["net"]), dict(ckpt["hyper_parameters"]["net"])
        diff = sorted(k for k in set(own) | set(theirs) if own.get(k) != theirs.get(k))
        shown = "; ".join(f"{k}: {theirs.get(k)!r} there, {own.get(k)!r} here" for k in diff[:4])
        raise VSLightningError(f"init_weights={init}: holds another network ({shown or str(exc)[:200]}); "
                               "choose the model=... it was trained with") from exc
    step = int(ckpt.get("global_step", (ckpt.get("release") or {}).get("global_step", -1)))
    rescaled = _keep_field_of_view(model.net, (ckpt.get("hyper_parameters") or {}).get("net") or {})
    log.info("init_weights=%s: network weights loaded (%d tensors, trained %d steps there)%s", init, len(state), step,
             f"; learned focal rescaled x{rescaled:.4g} to the new input width" if rescaled else "")
    out = {"path": str(path), "tensors": len(state), "source_global_step": step}
    if rescaled:
        out["focal_rescaled_by"] = rescaled
    return out


def _keep_field_of_view(net, source_net_cfg) -> float | None:
    """Let a network whose weights depend on the input size adapt to the source's
    (``net.adapt_to_source_size``, e.g. the rigid head's focal in input pixels); the factor or None."""
    adapt = getattr(net, "adapt_to_source_size", None)
    size = source_net_cfg.get("image_size")
    return adapt(tuple(int(v) for v in size)) if adapt is not None and size else None


def build_callbacks(cfg: DictConfig) -> list[Any]:
    from hydra.utils import instantiate

    out = []
    for name, cb in (cfg.get("callbacks") or {}).items():
        if cb is not None and "_target_" in cb:
            out.append(instantiate(cb))
    return out


def build_loggers(cfg: DictConfig, run_dir: Path) -> list[Any]:
    from hydra.utils import instantiate

    out = []
    for name, lg in (cfg.get("logger") or {}).items():
        if lg is None or "_target_" not in lg:
            continue
        if "wandb" in str(lg._target_).lower():
            # keep every wandb file inside the run dir; offline unless logger.wandb.offline=false
            # (assigned, not setdefault: each job of a multirun has its own run dir)
            os.environ["WANDB_DIR"] = str(run_dir)
            os.environ["WANDB_MODE"] = "offline" if lg.get("offline", True) else "online"
            (run_dir / "wandb").mkdir(parents=True, exist_ok=True)
        out.append(instantiate(lg))
    return out


def resolve_ckpt_path(ckpt_path: str | None, run_dir: Path) -> str | None:
    """``None`` -> fresh run; ``"last"`` -> ``<run_dir>/checkpoints/last.ckpt`` if it
    exists (else a fresh run, with a log line); a path must exist."""
    if ckpt_path in (None, "", "null", "none", "None"):
        return None
    if str(ckpt_path) == "last":
        p = run_dir / "checkpoints" / "last.ckpt"
        if p.is_file():
            log.info("resuming from %s", p)
            return str(p)
        log.info("ckpt_path=last: no %s yet, starting a fresh run", p)
        return None
    p = Path(str(ckpt_path)).expanduser()
    if not p.is_file():
        raise VSLightningError(f"ckpt_path={ckpt_path}: no such checkpoint file")
    return str(p)


def resolved_container(cfg: DictConfig) -> dict[str, Any]:
    """``cfg`` as plain dicts, resolved; values that cannot be resolved here (e.g.
    ``${hydra:...}`` outside a Hydra run) are kept as their interpolation string."""
    try:
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except Exception:
        pass

    def walk(node: Any) -> Any:
        if OmegaConf.is_dict(node):
            out = {}
            for key in node.keys():
                try:
                    out[key] = walk(node[key]) if OmegaConf.is_config(node[key]) else node[key]
                except Exception:
                    out[key] = str(node._get_node(key)._value())
            return out
        if OmegaConf.is_list(node):
            return [walk(node[i]) if OmegaConf.is_config(node[i]) else node[i] for i in range(len(node))]
        return node

    return walk(cfg)


def _float_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in metrics.items():
        try:
            f = float(v)
        except (TypeError, ValueError):
            continue
        out[k] = f if math.isfinite(f) else None  # JSON has no NaN
    return out


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def train(cfg: DictConfig, callbacks: list[Any] | None = None,
          prepare_data: Callable[[DictConfig], None] | None = None) -> float | None:
    """Fit the model described by ``cfg``; returns ``cfg.optimized_metric`` (for sweepers).

    ``callbacks`` are added to those of ``cfg.callbacks`` (for programmatic use/tests).
    ``prepare_data(cfg)`` runs once the settings are checked and before the data is opened:
    ``train.py`` passes :func:`vs_lightning.data.render.ensure_training_data` (render the
    default synthetic data when it is missing); the training itself renders nothing.

    Writes into the run dir: ``checkpoints/{last,best}.ckpt``, ``config.yaml`` (the
    resolved config), the logger's files and ``metrics.json`` (final validation
    metrics, best score/checkpoint, steps, wall time, status).
    """
    from vs_lightning.models.config_check import check_train_config

    t0 = time.time()
    # bad settings and bad data fail here, before the run dir (a resumed run's config.yaml,
    # checkpoints, metrics) is touched — and before Lightning is imported (≈ 8 s cold), so a
    # mistyped setting is reported at once
    check_train_config(cfg)
    run_dir = output_dir(cfg)
    if prepare_data is not None:
        prepare_data(cfg)
    check_training_data(cfg)
    import lightning as L
    from hydra.utils import instantiate

    from vs_lightning.models.callbacks import NonFiniteLossError
    if cfg.get("threads"):
        import torch

        torch.set_num_threads(int(cfg.threads))
    if cfg.get("seed") is not None:
        L.seed_everything(int(cfg.seed), workers=True)
    datamodule = instantiate(cfg.data)
    if hasattr(datamodule, "setup"):
        datamodule.setup("fit")  # opens (and checks) the data sets now; Lightning's call is then a no-op

    run_dir.mkdir(parents=True, exist_ok=True)
    hparams = resolved_container(cfg)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(hparams)))
    model = build_model(cfg)
    callbacks = build_callbacks(cfg) + list(callbacks or [])
    loggers = build_loggers(cfg, run_dir)
    if not loggers:  # LearningRateMonitor refuses to run without a logger
        from lightning.pytorch.callbacks import LearningRateMonitor

        callbacks = [c for c in callbacks if not isinstance(c, LearningRateMonitor)]

    extra: dict[str, Any] = {}
    if cfg.get("max_minutes"):
        import datetime

        extra["max_time"] = datetime.timedelta(minutes=float(cfg.max_minutes))
    trainer: L.Trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False, **extra)

    ckpt_path = resolve_ckpt_path(cfg.get("ckpt_path"), run_dir)
    earlier = _earlier_curves(trainer.loggers, ckpt_path)  # read before a CSVLogger starts afresh
    for lg in trainer.loggers:
        lg.log_hyperparams(hparams)
    _log_earlier_curves(earlier)
    status = "finished"
    message = None
    try:
        trainer.fit(model, datamodule=datamodule, ckpt_path=ckpt_path)
    except NonFiniteLossError as exc:
        _write_metrics(run_dir, cfg, trainer, model, t0, "non_finite_loss", str(exc))
        _finish_loggers(trainer)
        raise
    except BaseException as exc:  # a crash or a kill-like interrupt: record it, re-raise
        _write_metrics(run_dir, cfg, trainer, model, t0, "failed", f"{type(exc).__name__}: {exc}")
        _finish_loggers(trainer)
        raise
    if getattr(model, "nonfinite", None) is not None:
        status = "non_finite_loss"
        guard = next((c for c in callbacks if hasattr(c, "message") and c.message), None)
        message = guard.message if guard else f"non-finite loss at step {model.nonfinite[0]}"
        log.error(message)
    elif trainer.interrupted:
        status = "interrupted"
    if (
        status == "finished"
        and "max_time" in extra
        and trainer.max_steps is not None
        and 0 < _final_global_step(trainer) < trainer.max_steps
    ):
        status = "time_limit"  # max_minutes reached before max_steps
        # loud: the network is not the one planned (the report says so too)
        log.warning("max_minutes=%s reached at step %d of %d planned: training stopped early (metrics.json status "
                    "time_limit). Raise max_minutes with the steps, or max_minutes=null (the DVC pipeline: "
                    "params.yaml train.max_minutes)", cfg.max_minutes, trainer.global_step, trainer.max_steps)
    if (
        status in ("finished", "time_limit")
        and not trainer.fast_dev_run
        and trainer.global_step > 0
        and getattr(model, "last_val_step", None) != trainer.global_step
        and _has_val(datamodule)
    ):
        # make metrics.json describe the final weights
        trainer.validate(model, datamodule=datamodule, verbose=False)

    metrics = _write_metrics(run_dir, cfg, trainer, model, t0, status, message)
    _finish_loggers(trainer)
    name = cfg.get("optimized_metric")
    if name and metrics["metrics"].get(name) is not None:
        return float(metrics["metrics"][name])
    return None


def check_training_data(cfg: DictConfig) -> None:
    """A missing ``data.root`` is an error that names the command which makes it (checked after
    the ``prepare_data`` step of :func:`train`, which may have rendered it)."""
    root = OmegaConf.select(cfg, "data.root", default=None)
    if root is None or Path(str(root)).expanduser().exists():
        return
    hint = ("; data.render_if_missing=true renders it when training through train.py" if
            cfg.data.get("render_if_missing", False) else "")
    raise VSLightningError(
        f"data.root={root}: directory not found; expected a 7-Scenes-format folder holding scene folders "
        f"(e.g. chess/, fire/). Synthetic data: `python -m vs_lightning.data.render out_dir={root}` "
        f"(or `dvc repro prepare` for data/synthetic){hint}")


def _finish_loggers(trainer) -> None:
    """Close a wandb run so the next job of a multirun starts its own."""
    for lg in trainer.loggers:
        if type(lg).__name__ == "WandbLogger":
            try:
                import wandb

                if wandb.run is not None:
                    wandb.finish()
            except Exception as exc:  # pragma: no cover
                log.warning("wandb.finish() failed: %s", exc)


def _earlier_curves(loggers, ckpt_path: str | None) -> list[tuple[Any, list[dict[str, str]]]]:
    """For a resumed run: each CSVLogger's earlier ``metrics.csv`` rows up to the checkpoint's
    step (rows of steps it re-runs are dropped, and so is the learning rate of its first step,
    which LearningRateMonitor logs again), so the curve stays one coherent run."""
    import csv

    from lightning.pytorch.loggers import CSVLogger

    from vs_lightning.models.callbacks import saved_step

    step = saved_step(ckpt_path) if ckpt_path else None
    out = []
    for lg in loggers:
        path = Path(lg.log_dir) / "metrics.csv" if isinstance(lg, CSVLogger) else None
        if step is None or path is None or not path.is_file():
            continue
        with path.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("step", "").isdigit()]
        keep = [r for r in rows if int(r["step"]) < step or (
            int(r["step"]) == step and any(v != "" for k, v in r.items() if k != "step" and not k.startswith("lr")))]
        out.append((lg, keep))
    return out


def _log_earlier_curves(earlier) -> None:
    for lg, rows in earlier:
        for r in rows:
            lg.log_metrics({k: float(v) for k, v in r.items() if k != "step" and v != ""}, step=int(r["step"]))
        lg.save()


def _has_val(datamodule) -> bool:
    """Whether the datamodule defines a validation loader."""
    from lightning.pytorch.core.hooks import DataHooks

    return type(datamodule).val_dataloader is not DataHooks.val_dataloader


def _best_checkpoint(trainer):
    from lightning.pytorch.callbacks import ModelCheckpoint

    cbs = [c for c in trainer.callbacks if isinstance(c, ModelCheckpoint)]
    monitored = [c for c in cbs if c.monitor is not None]
    return (monitored or cbs or [None])[0]


def _final_global_step(trainer) -> int:
    """``trainer.global_step``; after ``ddp_spawn`` the main process's loops are not
    updated, so the step is read from the ``last.ckpt`` the workers wrote."""
    step = int(trainer.global_step)
    if step > 0 or trainer.world_size <= 1:
        return step
    from lightning.pytorch.callbacks import ModelCheckpoint

    from vs_lightning.models.callbacks import saved_step

    for cb in trainer.callbacks:
        if isinstance(cb, ModelCheckpoint) and cb.save_last and cb.dirpath:
            saved = saved_step(cb.format_checkpoint_name({}, cb.CHECKPOINT_NAME_LAST))
            if saved is not None:
                return saved
    return step


def _write_metrics(run_dir, cfg, trainer, model, t0, status, message) -> dict[str, Any]:
    best = _best_checkpoint(trainer)
    metrics = {
        "status": status,
        "message": message,
        "global_step": _final_global_step(trainer),
        "max_steps": int(trainer.max_steps) if trainer.max_steps is not None else None,
        "epoch": int(trainer.current_epoch),
        "wall_time_s": round(time.time() - t0, 3),
        "metrics": _float_metrics({k: v for k, v in trainer.callback_metrics.items() if k.startswith("val/")}),
        "best_model_path": getattr(best, "best_model_path", None) or None,
        "best_model_score": (
            float(best.best_model_score) if best is not None and best.best_model_score is not None else None
        ),
        "model": str(cfg.model.get("_target_", "")),
        "transfer": getattr(model, "transfer_report", None),
        "init_weights": getattr(model, "init_report", None),
    }
    if trainer.is_global_zero:
        _write_json(run_dir / "metrics.json", metrics)
    return metrics
