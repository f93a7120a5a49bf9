"""LightningModule of the contact U-Net: the segmentation module (BCE + Dice via ``loss``) plus IoU per
material on the test split, the held-out figure the paper reports (0.967 on real frames)."""
from __future__ import annotations

from collections import defaultdict
from typing import Any

import torch

from training.lit.segmentation import SegmentationModule, batch_iou


class TactileSegmentationModule(SegmentationModule):
    """Same training/validation/checkpoint behaviour as :class:`SegmentationModule`; test also records
    one IoU per frame with its material, summarised in :attr:`test_iou_per_material`."""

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
        # Explicit signature (not *args): Lightning saves the init arguments as plain hyper-parameters.
        super().__init__(model, loss, optim, threshold, postprocess, data_meta, seed)
        self._test_rows: list[tuple[str, float]] = []
        self.test_iou_per_material: dict[str, dict[str, float]] = {}

    def on_test_epoch_start(self) -> None:
        self._test_rows = []

    def test_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        logits = self(batch["image"])
        loss = self.criterion(logits, batch["mask"])
        iou = batch_iou(logits, batch["mask"], self.threshold)
        n = batch["image"].shape[0]
        self.log("test/loss", loss, on_epoch=True, batch_size=n)
        self.log("test/iou", iou.mean(), on_epoch=True, batch_size=n)
        materials = batch.get("material") or ["unknown"] * n
        self._test_rows.extend(zip(materials, iou.tolist(), strict=True))

    def on_test_epoch_end(self) -> None:
        groups: dict[str, list[float]] = defaultdict(list)
        for material, iou in self._test_rows:
            groups[material].append(iou)
        self.test_iou_per_material = {
            m: {"mean_iou": float(sum(v) / len(v)), "n_frames": len(v)} for m, v in sorted(groups.items())
        }
        for m, rec in self.test_iou_per_material.items():
            self.log(f"test/iou_{m}", torch.tensor(rec["mean_iou"]))
