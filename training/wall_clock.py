"""A Lightning callback that puts wall-clock time beside every validation metric.

Why: issue 14 compares recipes as learning curves (validation IoU against wall time, not epochs), and
models of very different step cost only compare fairly on the clock. The CSV logger then holds
``time/wall_min`` in the same rows as ``val/iou``.
"""
from __future__ import annotations

import time

from lightning.pytorch import Callback, LightningModule, Trainer


class WallClock(Callback):
    """Log minutes since the start of fit at the end of each validation epoch (sanity checks excluded)."""

    def __init__(self) -> None:
        self._start: float | None = None

    def on_fit_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        self._start = time.perf_counter()

    def on_validation_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        if self._start is None or trainer.sanity_checking:
            return
        pl_module.log("time/wall_min", (time.perf_counter() - self._start) / 60.0, on_epoch=True)
