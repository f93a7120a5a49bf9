"""A Lightning callback that puts wall-clock time beside every validation metric.

Why: issue 14 compares recipes as learning curves (validation IoU against wall time, not epochs), and
models of very different step cost only compare fairly on the clock. The CSV logger then holds
``time/wall_min`` in the same rows as ``val/iou``. The minutes survive a resume (``ckpt_path=...``): the clock
is saved in every checkpoint and goes on from there, as Lightning's own ``max_time`` timer does.
"""
from __future__ import annotations

import time
from typing import Any

from lightning.pytorch import Callback, LightningModule, Trainer


class WallClock(Callback):
    """Log minutes since the start of fit at the end of each validation epoch (sanity checks excluded)."""

    def __init__(self) -> None:
        self._start: float | None = None
        self._offset_s = 0.0  # minutes of the run before a resume, in seconds

    def elapsed_s(self) -> float:
        return self._offset_s + (0.0 if self._start is None else time.perf_counter() - self._start)

    def on_fit_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        self._start = time.perf_counter()

    def on_validation_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        if self._start is None or trainer.sanity_checking:
            return
        pl_module.log("time/wall_min", self.elapsed_s() / 60.0, on_epoch=True)

    def state_dict(self) -> dict[str, Any]:
        return {"elapsed_s": self.elapsed_s()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        # restored before on_fit_start's clock starts, so the run's earlier minutes come first
        self._offset_s = float(state_dict.get("elapsed_s", 0.0))
