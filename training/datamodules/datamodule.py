"""LightningDataModule over either dataset layout."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from training.datamodules.datasets import Sample, discover, load_sample, split_samples
from training.datamodules.transforms import IMAGENET_MEAN, IMAGENET_STD, build_transform


class SegmentationDataset(Dataset):
    def __init__(self, samples: list[Sample], transform: Callable[..., tuple[torch.Tensor, torch.Tensor]]) -> None:
        self.samples, self.transform = samples, transform

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict[str, Any]:
        img, mask = load_sample(self.samples[i])
        x, y = self.transform(img, mask)
        return {"image": x, "mask": y, "index": i}


class SegmentationDataModule(L.LightningDataModule):
    """Discovers samples, splits them with a seed (or a split file), and serves augmented batches."""

    def __init__(
        self,
        root: str,
        layout: str = "auto",
        img_size: int = 224,
        batch_size: int = 16,
        num_workers: int = 4,
        split: Sequence[float] = (0.8, 0.1, 0.1),
        split_seed: int = 0,
        split_file: str | None = None,
        val_root: str | None = None,
        augment: dict[str, Any] | None = None,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        pin_memory: bool = False,
    ) -> None:
        super().__init__()
        self.root, self.layout, self.img_size = root, layout, int(img_size)
        self.batch_size, self.num_workers, self.pin_memory = int(batch_size), int(num_workers), pin_memory
        self.split, self.split_seed, self.split_file = tuple(split), int(split_seed), split_file
        self.val_root = val_root
        self.augment = dict(augment or {})
        self.mean, self.std = tuple(mean), tuple(std)
        self.splits: dict[str, list[Sample]] = {}

    def setup(self, stage: str | None = None) -> None:
        if self.splits:
            return
        samples = discover(self.root, self.layout)
        if self.val_root:  # a separate validation directory: train on all of root
            self.splits = {"train": samples, "val": discover(self.val_root, self.layout), "test": []}
        else:
            self.splits = split_samples(samples, self.split, self.split_seed, self.split_file)

    def _loader(self, name: str, train: bool) -> DataLoader:
        tf = build_transform(self.img_size, train, mean=self.mean, std=self.std, **(self.augment if train else {}))
        ds = SegmentationDataset(self.splits[name], tf)
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            shuffle=train,
            drop_last=train and len(ds) > self.batch_size,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
