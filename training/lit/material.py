"""LightningModule for the visual-tactile material classifier (paper IV.C) and its numpy metrics."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import lightning as L
import numpy as np
import torch
from torch import nn

from core.materials import MATERIALS
from training.checkpoint_io import load_branch_inits
from training.models import build_model


def confusion_matrix(y_true: Sequence[int], y_pred: Sequence[int], num_classes: int) -> np.ndarray:
    """(C, C) counts, rows = true class, columns = predicted class."""
    cm = np.zeros((num_classes, num_classes), np.int64)
    np.add.at(cm, (np.asarray(y_true, np.int64), np.asarray(y_pred, np.int64)), 1)
    return cm


def classification_report(cm: np.ndarray, class_names: Sequence[str]) -> dict[str, Any]:
    """Accuracy, per-class precision / recall / support and their macro means (classes with support only).

    Precision of a never-predicted class is reported as None rather than 0: nothing was claimed."""
    cm = np.asarray(cm)
    tp = np.diag(cm).astype(float)
    support, predicted = cm.sum(1), cm.sum(0)
    per = {}
    for c, name in enumerate(class_names):
        per[name] = {
            "precision": float(tp[c] / predicted[c]) if predicted[c] else None,
            "recall": float(tp[c] / support[c]) if support[c] else None,
            "support": int(support[c]),
        }
    rec = [v["recall"] for v in per.values() if v["recall"] is not None]
    prec = [v["precision"] if v["precision"] is not None else 0.0 for v in per.values() if v["support"]]
    total = int(cm.sum())
    return {"accuracy": float(tp.sum() / total) if total else None, "n": total,
            "macro_recall": float(np.mean(rec)) if rec else None,
            "macro_precision": float(np.mean(prec)) if prec else None,
            "per_class": per, "confusion": cm.tolist(), "class_names": list(class_names)}


class MaterialModule(L.LightningModule):
    """Cross-entropy, Adam (lr 1e-4, weight decay 1e-4) and ReduceLROnPlateau on val/loss (factor 0.5).

    Hyper-parameters are plain dicts so checkpoints load with ``torch.load(weights_only=True)``; the network
    lives in ``self.net`` so ``training.checkpoint_io.model_from_checkpoint`` rebuilds it.
    """

    def __init__(
        self,
        model: dict[str, Any],
        optim: dict[str, Any],
        class_names: Sequence[str] = MATERIALS,
        label_smoothing: float = 0.0,
        data_meta: dict[str, Any] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        # Recorded in hparams["model"] so model_from_checkpoint rebuilds a head of the right width.
        model = {**model, "num_classes": len(class_names)}
        class_names = list(class_names)
        self.save_hyperparameters()
        self.class_names = tuple(class_names)
        self.net = build_model(load_branch_inits(model))  # staged fusion: branch weights from their runs
        self.variant = str(model.get("variant", "fused"))
        self.criterion = nn.CrossEntropyLoss(label_smoothing=float(label_smoothing))
        self.best_val_acc = 0.0
        self._preds: dict[str, list[torch.Tensor]] = {}

    def forward(self, visual: torch.Tensor, tactile: torch.Tensor, has_tactile: torch.Tensor) -> torch.Tensor:
        return self.net(visual, tactile, has_tactile)

    def _step(self, batch: dict[str, torch.Tensor], stage: str) -> torch.Tensor:
        logits = self(batch["visual"], batch["tactile"], batch["has_tactile"])
        loss = self.criterion(logits, batch["label"])
        pred = logits.detach().argmax(1)
        n = batch["label"].shape[0]
        self.log(f"{stage}/loss", loss, prog_bar=True, on_step=stage == "train", on_epoch=True, batch_size=n)
        self.log(f"{stage}/acc", (pred == batch["label"]).float().mean(), prog_bar=True, on_epoch=True, batch_size=n)
        if stage != "train":
            self._preds.setdefault(stage, []).append(torch.stack([batch["label"], pred], 1).cpu())
        return loss

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "val")

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "test")

    def _report(self, stage: str) -> dict[str, Any] | None:
        rows = self._preds.pop(stage, [])
        if not rows:
            return None
        yp = torch.cat(rows).numpy()
        return classification_report(confusion_matrix(yp[:, 0], yp[:, 1], len(self.class_names)), self.class_names)

    def on_validation_epoch_end(self) -> None:
        rep = self._report("val")
        if rep and not self.trainer.sanity_checking:
            self.best_val_acc = max(self.best_val_acc, float(rep["accuracy"]))
            if rep["macro_recall"] is not None:
                self.log("val/macro_recall", rep["macro_recall"])
        self.log("val/acc_best", self.best_val_acc)

    def on_test_epoch_end(self) -> None:
        rep = self._report("test")
        if rep:
            self.test_report = rep
            for name, v in rep["per_class"].items():
                if v["recall"] is not None:
                    self.log(f"test/recall_{name}", v["recall"])

    def param_groups(self, lr: float, lr_scale: dict[str, Any] | None = None) -> list[dict[str, Any]]:
        """One Adam group per part of the network (visual, tactile, head), at ``lr * lr_scale[part]``.

        Separate groups let the parts that start from random init (tactile CNN, head) take a larger lr than
        a pretrained visual branch; ``lr_scale`` 1 everywhere is the paper's single lr. Why it is offered:
        docs/training.md, "Material classifier: can it fit?"."""
        scales = {k: float(v) for k, v in dict(lr_scale or {}).items()}
        parts = ("visual", "tactile", "head")
        unknown = sorted(set(scales) - set(parts))
        if unknown:
            raise ValueError(f"optim.lr_scale: unknown parts {unknown}; use {list(parts)}")
        groups = []
        for part in parts:
            mod = getattr(self.net, part, None)
            if mod is None:
                continue
            groups.append({"params": list(mod.parameters()), "lr": lr * scales.get(part, 1.0), "name": part})
        n_grouped = sum(len(g["params"]) for g in groups)
        if n_grouped != len(list(self.net.parameters())):
            raise RuntimeError("material model has parameters outside visual/tactile/head")
        return groups

    def configure_optimizers(self) -> Any:
        cfg = dict(self.hparams.optim)
        name = str(cfg.pop("name", "adam")).lower()
        sched = cfg.pop("scheduler", None)
        plateau = dict(cfg.pop("plateau", None) or {})
        if name != "adam":
            raise ValueError(f"optim.name={name!r}: the material classifier uses adam (paper IV.C)")
        groups = self.param_groups(float(cfg.get("lr", 1e-4)), cfg.get("lr_scale"))
        opt = torch.optim.Adam(groups, weight_decay=float(cfg.get("weight_decay", 1e-4)))
        if sched in (None, "none"):
            return opt
        if sched != "plateau":
            raise ValueError(f"optim.scheduler={sched!r} must be null or plateau")
        monitor = plateau.pop("monitor", "val/loss")
        # min_lr_fraction floors each group's lr at a fraction of its initial lr, which caps the number of
        # halvings: on a small, noisy val set the scheduler otherwise halves until nothing trains (docs/training.md).
        fraction = plateau.pop("min_lr_fraction", None)
        if fraction is not None and "min_lr" not in plateau:
            plateau["min_lr"] = [g["lr"] * float(fraction) for g in groups]
        rop = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", factor=float(plateau.pop("factor", 0.5)),
                                                         **plateau)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": rop, "monitor": monitor, "interval": "epoch"}}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["best_val_acc"] = self.best_val_acc

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self.best_val_acc = float(checkpoint.get("best_val_acc", 0.0))
