"""The LightningModule: :class:`PoseRegressor`.

Every constructor argument is a plain, serialisable config (a mapping with a
``_target_``, as in the Hydra configs), and all of them are saved in the
checkpoint's ``hyper_parameters``, so a checkpoint alone rebuilds the network
(:class:`vs_lightning.models.estimator.PoseEstimator` does so without Lightning).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
import torch

from vs_lightning.geometry_torch import normalize_quaternion, quaternion_angle
from vs_lightning.models.head import normalize_pose
from vs_lightning.models.utils import build_net, instantiate_plain, to_plain

__all__ = ["PoseRegressor", "pose_errors", "resolve_scheduler_config", "DEFAULT_LOSS", "DEFAULT_OPTIMIZER"]

DEFAULT_LOSS = {"_target_": "vs_lightning.models.losses.PoseNetLoss", "beta": 1.0,
                "translation_unit": "m", "norm": "l2"}
DEFAULT_OPTIMIZER = {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 1e-4, "betas": [0.9, 0.99]}


def pose_errors(pred: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample translation error (m) and rotation error (deg) of the *normalised*
    prediction ``(B, 7)`` against the target ``(B, 7)``, both ``[t (m), q wxyz]``.
    Sign-invariant in q (:func:`vs_lightning.geometry_torch.quaternion_angle`)."""
    pred = normalize_pose(pred.detach().float())
    target = target.detach().float()
    t_err = (pred[:, :3] - target[:, :3]).norm(dim=1)
    angle = quaternion_angle(pred[:, 3:], normalize_quaternion(target[:, 3:], eps=1e-12))
    return t_err, angle * (180.0 / math.pi)


def resolve_scheduler_config(sch: Mapping[str, Any], total: int) -> tuple[dict[str, Any], str, int, Any]:
    """Split a scheduler config into (constructor config, interval, frequency, monitor)
    and fill the run-length-dependent values: ``T_max``/``total_steps``/``total_iters``
    left ``None`` become ``total``; a float ``step_size`` in (0, 1) becomes
    ``round(step_size * total)`` (e.g. 0.4 of 75,000 = 30,000)."""
    sch = dict(sch)
    interval = sch.pop("interval", "step")
    frequency = int(sch.pop("frequency", 1))
    monitor = sch.pop("monitor", None)
    if interval not in ("step", "epoch"):
        from vs_lightning.errors import VSLightningError

        raise VSLightningError(f"scheduler.interval={interval!r}: expected 'step' or 'epoch'")
    for key in ("T_max", "total_steps", "total_iters"):
        if key in sch and sch[key] is None:
            sch[key] = max(1, int(total))
    step_size = sch.get("step_size")
    if isinstance(step_size, float) and 0 < step_size < 1:
        sch["step_size"] = max(1, int(round(step_size * total)))
    elif step_size is not None:
        sch["step_size"] = int(step_size)
    return sch, interval, frequency, monitor


class PoseRegressor(L.LightningModule):
    """Relative-pose regression from an image pair (Saxena et al. 2017).

    Args:
        net: network config, e.g. ``{"_target_": "vs_lightning.models.flownet.FlowNetSPose",
            "width": 1.0, "image_size": [384, 512], "fc_dim": 1024, "dropout": 0.5}``.
            ``pretrained`` (a FlowNetS checkpoint path) may be present: it is kept for the
            record but applied by :func:`vs_lightning.models.training.train`, not here.
        loss: loss config (:mod:`vs_lightning.models.losses`).
        optimizer: optimiser config; ``params`` is supplied (``_partial_`` style).
        scheduler: LR-scheduler config plus ``interval`` ("step" | "epoch") and
            ``frequency``; ``T_max``/``total_steps`` left ``null`` are filled with the
            run's total optimiser steps; a ``step_size`` in (0, 1) is a fraction of them.
        image_size: (H, W) the network sees; defaults to ``net["image_size"]``.
        mean: per-channel RGB mean subtracted after /255 (FlowNet's), for inference.

    Batches are dicts with ``current``, ``desired`` (B×3×H×W) and ``pose`` (B×7,
    ``[t (m), q wxyz]``). ``forward(current, desired)`` returns the raw (B, 7) output;
    :meth:`predict_pose` the normalised one.
    """

    def __init__(
        self,
        net: Mapping[str, Any],
        loss: Mapping[str, Any] | None = None,
        optimizer: Mapping[str, Any] | None = None,
        scheduler: Mapping[str, Any] | None = None,
        image_size: Sequence[int] | None = None,
        mean: Sequence[float] | None = None,
    ) -> None:
        super().__init__()
        net = to_plain(net)
        if image_size is None:
            image_size = net.get("image_size")
        if image_size is None:
            raise ValueError("PoseRegressor: image_size is required (argument or net.image_size)")
        image_size = [int(image_size[0]), int(image_size[1])]
        if "image_size" in net:
            net["image_size"] = image_size
        if mean is None:
            from vs_lightning.preprocess import FLOWNET_MEAN_RGB

            mean = FLOWNET_MEAN_RGB
        self.save_hyperparameters(
            {
                "net": net,
                "loss": to_plain(loss) if loss is not None else dict(DEFAULT_LOSS),
                "optimizer": to_plain(optimizer) if optimizer is not None else dict(DEFAULT_OPTIMIZER),
                "scheduler": to_plain(scheduler) if scheduler is not None else None,
                "image_size": image_size,
                "mean": [float(m) for m in mean],
            }
        )
        self.net = build_net(net)
        #: weight of the auxiliary flow loss (0: the paper's pose-only loss); needs depth in batches
        self.flow_weight = float(net.get("flow_weight") or 0.0)
        #: weight of the auxiliary inverse-depth loss of networks that predict depth (forward_with_aux)
        self.depth_weight = float(net.get("depth_weight") or 0.0)
        #: relative weights of the flow pyramid levels [flow2, flow3, …, flow6]; each level's
        #: end-point error is in that level's own pixels, so equal weights already favour flow2
        self.flow_scale_weights = [float(w) for w in (net.get("flow_scale_weights") or [1.0])]
        if not 1 <= len(self.flow_scale_weights) <= 5 or any(w < 0 for w in self.flow_scale_weights):
            from vs_lightning.errors import VSLightningError

            raise VSLightningError(
                f"model.flow_scale_weights={list(self.flow_scale_weights)}: expected 1 to 5 weights ≥ 0 "
                "for [flow2, flow3, flow4, flow5, flow6]")
        self.loss_fn = instantiate_plain(self.hparams.loss)
        self._val_t: list[torch.Tensor] = []
        self._val_r: list[torch.Tensor] = []
        self._val_loss: list[torch.Tensor] = []
        self._val_epe: list[torch.Tensor] = []
        #: (global_step, value) of the first non-finite training loss, else None
        self.nonfinite: tuple[int, float] | None = None
        #: global step of the last (non-sanity) validation, else None
        self.last_val_step: int | None = None

    # ------------------------------------------------------------------ inference
    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        return self.net(current, desired)

    @torch.no_grad()
    def predict_pose(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Normalised pose ``(B, 7) = [t (m), unit q wxyz with w >= 0]``."""
        return normalize_pose(self.net(current, desired))

    # ------------------------------------------------------------------ training
    def forward_loss(self, batch: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        has_depth = "current_depth" in batch and "K" in batch
        use_flow = self.flow_weight > 0 and has_depth and hasattr(self.net, "forward_with_flow")
        use_depth = self.depth_weight > 0 and "current_depth" in batch and hasattr(self.net, "forward_with_aux")
        aux: dict[str, Any] = {}
        if use_depth:
            pred, aux = self.net.forward_with_aux(batch["current"], batch["desired"])
            flows = aux["flows"]
        elif use_flow:
            pred, flows = self.net.forward_with_flow(batch["current"], batch["desired"])
        else:
            pred = self.net(batch["current"], batch["desired"])
        target = batch["pose"].to(pred.dtype)
        out = self.loss_fn(pred.float(), target.float())
        if use_flow:
            from vs_lightning.models.losses import flow_epe, rigid_flow

            flow_loss = 0.0
            for level, (w, flow) in enumerate(zip(self.flow_scale_weights, flows)):
                if w == 0 and level > 0:
                    continue
                gt, valid = rigid_flow(batch["current_depth"].float(), batch["K"].float(),
                                       batch["T_c_cs"].float(), tuple(flow.shape[-2:]))
                epe = flow_epe(flow.float(), gt, valid)
                if level == 0:
                    out = dict(out)
                    out["flow_epe"] = epe.detach()  # flow2, the map the head reads
                flow_loss = flow_loss + w * epe
            out["loss"] = out["loss"] + self.flow_weight * flow_loss
        if use_depth:
            from vs_lightning.models.losses import coarse_inverse_depth

            inv = aux["inv_depth"][:, 0].float()
            gt, valid = coarse_inverse_depth(batch["current_depth"].float(), tuple(inv.shape[-2:]))
            # L1 on inverse depth (1/m): bounded for far points, weights the near ones that carry parallax
            depth_err = ((inv - gt).abs() * valid).sum() / valid.sum().clamp(min=1)
            out = dict(out)
            out["depth_err"] = depth_err.detach()
            out["loss"] = out["loss"] + self.depth_weight * depth_err
        return pred, out

    def training_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> torch.Tensor | None:
        _, out = self.forward_loss(batch)
        loss = out["loss"]
        if not torch.isfinite(loss.detach()).all():
            # Skip backward and the optimiser update for this batch: the weights stay
            # finite. FiniteLossGuard (callbacks) turns this into a stop / an error.
            if self.nonfinite is None:
                self.nonfinite = (int(self.global_step), float(loss.detach().float().cpu()))
            self.trainer.should_stop = True
            if self.trainer.world_size > 1:
                # DDP all-reduces gradients in backward: every rank must run one. A zero
                # loss on the parameters gives zero, finite gradients.
                return sum((p * 0.0).sum() for p in self.parameters() if p.requires_grad)
            return None
        bs = batch["current"].shape[0]
        # the loggers' x-axis: optimiser steps done once this one is (the checkpoints' global_step),
        # not Lightning's 0-based batch index
        self.log("step", float(self.global_step + 1), on_step=True, on_epoch=False, batch_size=bs)
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=False, batch_size=bs)
        for key in ("loss_t", "loss_q", "s_x", "s_q", "flow_epe", "depth_err"):
            if key in out:
                self.log(f"train/{key}", out[key], on_step=True, on_epoch=False, batch_size=bs)
        return loss

    def on_validation_epoch_start(self) -> None:
        self._val_t, self._val_r, self._val_loss, self._val_epe = [], [], [], []

    def validation_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> None:
        pred, out = self.forward_loss(batch)
        t_err, r_err = pose_errors(pred, batch["pose"])
        self._val_t.append(t_err)
        self._val_r.append(r_err)
        self._val_loss.append(out["loss"].detach().float().reshape(1).expand(t_err.shape[0]))
        if "flow_epe" in out:
            self._val_epe.append(out["flow_epe"].float().reshape(1).expand(t_err.shape[0]))

    def on_validation_epoch_end(self) -> None:
        if not self._val_t:
            return
        t = torch.cat(self._val_t)
        r = torch.cat(self._val_r)
        lv = torch.cat(self._val_loss)
        if self.trainer.world_size > 1:
            t, r, lv = (self.all_gather(x).reshape(-1) for x in (t, r, lv))
        t_cm = t * 100.0
        metrics = {
            "val/loss": lv.mean(),
            "val/trans_err_median_cm": t_cm.median(),
            "val/trans_err_mean_cm": t_cm.mean(),
            "val/rot_err_median_deg": r.median(),
            "val/rot_err_mean_deg": r.mean(),
        }
        # One scalar for ModelCheckpoint/early stopping: 1 cm weighs as much as 1 degree.
        metrics["val/pose_err"] = metrics["val/trans_err_median_cm"] + metrics["val/rot_err_median_deg"]
        if self._val_epe:
            epe = torch.cat(self._val_epe)
            if self.trainer.world_size > 1:
                epe = self.all_gather(epe).reshape(-1)
            metrics["val/flow_epe"] = epe.mean()
        if not torch.isfinite(metrics["val/pose_err"]):
            metrics["val/pose_err"] = torch.tensor(float("inf"), device=t.device)
        if not self.trainer.sanity_checking:
            self.last_val_step = int(self.global_step)
        pose_err = metrics.pop("val/pose_err")
        # already gathered over ranks: identical on every rank, so the sync is a no-op mean
        sync = self.trainer.world_size > 1
        self.log_dict(metrics, prog_bar=False, sync_dist=sync)
        self.log("val/pose_err", pose_err, prog_bar=True, sync_dist=sync)
        self.log("step", float(self.global_step))  # the loggers' x-axis (see training_step)
        self._val_t, self._val_r, self._val_loss, self._val_epe = [], [], [], []

    # ------------------------------------------------------------------ optimisers
    def configure_optimizers(self) -> Any:
        optimizer = instantiate_plain(self.hparams.optimizer, self.parameters())
        sch = self.hparams.scheduler
        if not sch or sch.get("_target_") is None:
            return optimizer
        sch = dict(sch)
        interval = sch.get("interval", "step")
        if interval == "step":
            total = int(self.trainer.estimated_stepping_batches)
        else:
            total = int(self.trainer.max_epochs or 1)
        sch, interval, frequency, monitor = resolve_scheduler_config(sch, total)
        scheduler = instantiate_plain(sch, optimizer)
        # name: LearningRateMonitor's column ("lr", not "lr-Adam")
        cfg: dict[str, Any] = {"scheduler": scheduler, "interval": interval, "frequency": frequency, "name": "lr"}
        if monitor:
            cfg["monitor"] = monitor
        return {"optimizer": optimizer, "lr_scheduler": cfg}
