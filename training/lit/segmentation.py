"""LightningModule for binary fragment segmentation (TransFragNet and the table-I baselines)."""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Timer

from training.losses import build_loss
from training.models import build_model


def batch_iou(logits: torch.Tensor, target: torch.Tensor, threshold: float = 0.5) -> torch.Tensor:
    """Per-image hard IoU, (N,); an empty prediction of an empty mask scores 1."""
    p = (torch.sigmoid(logits) >= threshold).flatten(1)
    t = target.flatten(1) > 0.5
    inter = (p & t).sum(1).float()
    union = (p | t).sum(1).float()
    return torch.where(union > 0, inter / union.clamp(min=1), torch.ones_like(union))



def cosine_time_factor(timer: Any) -> Callable[[int], float]:
    """The lr factor of ``optim.scheduler=cosine_time``: half a cosine over the elapsed share of the
    budget, read from ``timer`` (Lightning's ``Timer``: ``time_elapsed`` / ``time_remaining`` of "train")
    at every step, so it follows the clock, not the step count."""

    def factor(_step: int) -> float:
        elapsed, left = timer.time_elapsed("train"), timer.time_remaining("train") or 0.0
        done = min(max(elapsed / max(elapsed + left, 1e-9), 0.0), 1.0)
        return 0.5 * (1.0 + math.cos(math.pi * done))

    return factor

class SegmentationModule(L.LightningModule):
    """Hyper-parameters are plain dicts so checkpoints load with ``torch.load(weights_only=True)``."""

    def __init__(
        self,
        model: dict[str, Any],
        loss: dict[str, Any],
        optim: dict[str, Any],
        threshold: float = 0.5,
        postprocess: dict[str, Any] | None = None,
        data_meta: dict[str, Any] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.net = build_model(model)
        self.criterion = build_loss(loss)
        self.threshold = threshold
        self.best_val_iou = 0.0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def _step(self, batch: dict[str, torch.Tensor], stage: str) -> torch.Tensor:
        logits = self(batch["image"])
        loss = self.criterion(logits, batch["mask"])
        iou = batch_iou(logits.detach(), batch["mask"], self.threshold).mean()
        n = batch["image"].shape[0]
        self.log(f"{stage}/loss", loss, prog_bar=True, on_step=stage == "train", on_epoch=True, batch_size=n)
        self.log(f"{stage}/iou", iou, prog_bar=True, on_epoch=True, batch_size=n)
        return loss

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "val")

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "test")

    def on_validation_epoch_end(self) -> None:
        iou = self.trainer.callback_metrics.get("val/iou")
        if iou is not None and not self.trainer.sanity_checking:
            self.best_val_iou = max(self.best_val_iou, float(iou))
        self.log("val/iou_best", self.best_val_iou, prog_bar=False)

    def configure_optimizers(self) -> Any:
        cfg = dict(self.hparams.optim)
        name = cfg.pop("name", "adam").lower()
        sched = cfg.pop("scheduler", None)
        if name == "adam":
            opt = torch.optim.Adam(self.parameters(), **cfg)
        elif name == "adamw":
            opt = torch.optim.AdamW(self.parameters(), **cfg)
        else:
            raise ValueError(f"optim.name={name!r} must be adam or adamw")
        if sched in (None, "none"):
            return opt
        if sched == "cosine":
            t_max = max(int(self.trainer.max_epochs or 1), 1)
            return {"optimizer": opt, "lr_scheduler": torch.optim.lr_scheduler.CosineAnnealingLR(opt, t_max)}
        if sched == "cosine_time":
            # A CPU recipe is a wall-clock budget (trainer.max_time), not an epoch count: the lr follows a
            # cosine over the budget's elapsed share, read from Lightning's own max_time timer, whose clock
            # a resumed run restores, so the decay goes on where the killed run stopped.
            timer = next((c for c in self.trainer.callbacks if isinstance(c, Timer)), None)
            if timer is None or timer.time_remaining("train") is None:
                raise ValueError("optim.scheduler=cosine_time needs trainer.max_time (the budget it decays over)")

            factor = cosine_time_factor(timer)
            return {"optimizer": opt, "lr_scheduler": {"scheduler": torch.optim.lr_scheduler.LambdaLR(opt, factor),
                                                       "interval": "step"}}
        raise ValueError(f"optim.scheduler={sched!r} must be null, cosine or cosine_time")

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["best_val_iou"] = self.best_val_iou

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self.best_val_iou = float(checkpoint.get("best_val_iou", 0.0))
