"""Training callbacks: a non-finite-loss guard and a checkpoint callback that
never writes non-finite weights and always leaves ``last.ckpt`` at the final step."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from lightning.pytorch.utilities import rank_zero_warn

from vs_lightning.errors import VSLightningError

__all__ = ["NonFiniteLossError", "FiniteLossGuard", "SafeModelCheckpoint", "parameters_finite", "saved_step"]


class NonFiniteLossError(VSLightningError):
    """Training produced a NaN/inf loss (or gradient); the message names the step."""


def parameters_finite(module: torch.nn.Module) -> bool:
    params = [p.detach() for p in module.parameters()]
    if not params:
        return True
    return bool(all(torch.isfinite(p).all() for p in params))


def _nonfinite_message(step: int, value: float, what: str = "loss") -> str:
    return (
        f"non-finite training {what} ({value}) at global step {step}; training stopped, "
        "no checkpoint was written with these weights. Lower optim.lr, set "
        "trainer.gradient_clip_val, or check the data (loss.beta / loss.translation_unit)."
    )


class FiniteLossGuard(Callback):
    """Stop training on the first non-finite loss or gradient.

    :class:`~vs_lightning.models.module.PoseRegressor` already skips the optimiser
    update of a batch whose loss is not finite and records ``(step, value)`` in
    ``pl_module.nonfinite``; this callback also catches non-finite gradients (from a
    finite loss) before the optimiser step, dropping them, and then

    - ``action="raise"`` (default): raises :class:`NonFiniteLossError` naming the step;
    - ``action="stop"``: logs the message and sets ``trainer.should_stop`` (a sweep goes
      on with its next run).

    :class:`SafeModelCheckpoint` refuses to save once this has tripped.
    """

    def __init__(self, action: str = "raise", check_grads: bool = True) -> None:
        if action not in ("raise", "stop"):
            raise VSLightningError(f"callbacks.finite_loss.action={action!r}: expected 'raise' or 'stop'")
        self.action = action
        self.check_grads = bool(check_grads)
        self.message: str | None = None
        self._what: str | None = None  # "gradient" when this callback found the non-finite value

    def on_before_optimizer_step(
        self, trainer: L.Trainer, pl_module: L.LightningModule, optimizer: torch.optim.Optimizer
    ) -> None:
        if not self.check_grads or getattr(pl_module, "nonfinite", None) is not None:
            return
        if str(trainer.precision).startswith("16"):
            return  # fp16 AMP: the GradScaler skips inf steps by design
        grads = [p.grad for p in pl_module.parameters() if p.grad is not None]
        if not grads:
            return
        norms = torch._foreach_norm(grads)
        total = torch.stack([n.float() for n in norms]).sum()
        if not torch.isfinite(total):
            # drop the gradients so this optimiser step changes nothing
            for p in pl_module.parameters():
                p.grad = None
            pl_module.nonfinite = (int(trainer.global_step), float(total.cpu()))
            self._what = "gradient"
            trainer.should_stop = True

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        info = getattr(pl_module, "nonfinite", None)
        if info is None:
            return
        step, value = info
        self.message = _nonfinite_message(step, value, self._what or "loss")
        trainer.should_stop = True
        if self.action == "raise":
            raise NonFiniteLossError(self.message)
        rank_zero_warn(self.message)


class SafeModelCheckpoint(ModelCheckpoint):
    """:class:`ModelCheckpoint` that

    - skips saving once a non-finite loss was seen or when any weight is non-finite
      (so ``best.ckpt`` / ``last.ckpt`` are never overwritten with NaNs);
    - with ``save_last``, also writes ``last.ckpt`` at the end of training when it does not
      hold the final step (e.g. the final step was not a multiple of ``every_n_train_steps``),
      so a resumed run sees the true final step.

    Only Lightning's public hooks are overridden: each saving hook runs the stock one unless
    the weights are bad; the end-of-training ``last.ckpt`` goes through ``trainer.save_checkpoint``.
    """

    def __init__(self, *args: Any, every_n_train_steps: int | None = None, train_time_interval: Any = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, every_n_train_steps=every_n_train_steps, train_time_interval=train_time_interval,
                         **kwargs)
        #: the triggers of on_train_batch_end saves (weights are only checked when one may fire)
        self.save_every_n_train_steps = int(every_n_train_steps or 0)
        self.save_on_time = train_time_interval is not None

    def _weights_bad(self, trainer: L.Trainer) -> bool:
        module = trainer.lightning_module
        if getattr(module, "nonfinite", None) is not None:
            return True
        if parameters_finite(module):
            return False
        rank_zero_warn("SafeModelCheckpoint: not writing a checkpoint: the weights are non-finite")
        return True

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        may_save = self.save_on_time or (
            self.save_every_n_train_steps > 0 and trainer.global_step % self.save_every_n_train_steps == 0)
        if may_save and self._weights_bad(trainer):
            return
        super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not self._weights_bad(trainer):
            super().on_train_epoch_end(trainer, pl_module)

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or not self._weights_bad(trainer):
            super().on_validation_end(trainer, pl_module)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        if not self._weights_bad(trainer):
            super().on_exception(trainer, pl_module, exception)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._weights_bad(trainer):
            return
        super().on_train_end(trainer, pl_module)
        if not self.save_last or trainer.fast_dev_run or self.dirpath is None:
            return
        path = self.format_checkpoint_name({}, self.CHECKPOINT_NAME_LAST)
        # rank 0 decides (it wrote the file) so that every rank makes the same save call
        stale = trainer.strategy.broadcast(saved_step(path) != trainer.global_step if trainer.is_global_zero else None)
        if stale:
            trainer.save_checkpoint(path, self.save_weights_only)
            self.last_model_path = path


def saved_step(path: str) -> int | None:
    """``global_step`` stored in a checkpoint file, else None (missing or unreadable)."""
    import os

    if not os.path.isfile(path):
        return None
    try:
        return int(torch.load(path, map_location="cpu", weights_only=True, mmap=True)["global_step"])
    except Exception:
        return None
