"""A Lightning callback that keeps one resumable checkpoint, refreshed after every training epoch.

Why not ``ModelCheckpoint(save_last=True)``: in Lightning 2.6 ``last.ckpt`` is refreshed only when a top-k
checkpoint is saved, i.e. when the monitored metric improved (docs/training.md), so after a flat stretch of
validation a killed run would resume from an old epoch. This file is always the latest state (weights,
optimiser, schedulers, loop counters and every callback's state, the ``max_time`` timer included), written
to a temporary name and renamed, so a kill mid-write leaves the previous one intact.

It is a ``Checkpoint`` so that Lightning runs it after the other callbacks, behind the ``ModelCheckpoint``
listed before it: the state it saves then already names the checkpoint that epoch kept (a resumed run tests
and exports that file, which must still exist).
"""
from __future__ import annotations

import os
from pathlib import Path

from lightning.pytorch import LightningModule, Trainer
from lightning.pytorch.callbacks import Checkpoint


class ResumeCheckpoint(Checkpoint):
    """Write ``path`` after every training epoch (not under fast_dev_run, which saves nothing)."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)

    def on_train_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        if trainer.fast_dev_run or trainer.sanity_checking:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        trainer.save_checkpoint(tmp)
        if trainer.is_global_zero:
            os.replace(tmp, self.path)
