"""Image -> probability -> mask, fragments (contours, longest-chord points) with a PyTorch model."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from training.checkpoint_io import model_from_checkpoint, sha256_file
from training.datamodules.transforms import IMAGENET_MEAN, IMAGENET_STD
from training.errors import TransFragInputError, check_postprocess
from training.infer.tta import tta_predict
from training.postprocess import Fragment, PostprocessParams, postprocess


@dataclass
class Prediction:
    prob: np.ndarray  # (H, W) float32 at the original image size
    mask: np.ndarray  # (H, W) bool after post-processing
    fragments: list[Fragment]


class Predictor:
    """Resizes to the model's fixed input size, predicts (optionally with TTA), resizes back."""

    def __init__(
        self,
        net: nn.Module,
        img_size: int,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        params: PostprocessParams | None = None,
        tta: bool = False,
        device: str = "cpu",
    ) -> None:
        self.net = net.eval().to(device)
        self.img_size, self.device, self.tta = int(img_size), device, tta
        self.mean = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1)
        self.params = params or PostprocessParams()
        self.source: dict[str, Any] = {}

    @classmethod
    def from_checkpoint(cls, path: str | Path, tta: bool = False, device: str = "cpu") -> Predictor:
        net, hp = model_from_checkpoint(path)
        dm = hp.get("data_meta") or {}
        try:
            pp = PostprocessParams.from_dict(hp.get("postprocess"))
        except (TypeError, ValueError) as e:
            raise TransFragInputError(f"checkpoint={path}: stored {e}") from None
        # A threshold of 5 stored in a checkpoint silently gives empty masks, as --threshold 5 did.
        check_postprocess(pp.to_dict(), f"checkpoint={path}: postprocess")
        size = dm.get("img_size", hp["model"].get("img_size", 224))
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise TransFragInputError(f"checkpoint={path}: data_meta.img_size={size!r} is not a positive integer")
        p = cls(net, size, dm.get("mean", IMAGENET_MEAN), dm.get("std", IMAGENET_STD), pp, tta, device)
        p.source = {"checkpoint": str(path), "sha256": sha256_file(path), "seed": hp.get("seed")}
        return p

    def preprocess(self, rgb: np.ndarray) -> torch.Tensor:
        x = cv2.resize(rgb, (self.img_size, self.img_size), interpolation=cv2.INTER_AREA)
        t = torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255.0
        return ((t - self.mean) / self.std).to(self.device)

    @torch.no_grad()
    def probability(self, rgb: np.ndarray) -> np.ndarray:
        x = self.preprocess(rgb)
        p = tta_predict(self.net, x) if self.tta else torch.sigmoid(self.net(x))
        h, w = rgb.shape[:2]
        p = F.interpolate(p, size=(h, w), mode="bilinear", align_corners=False)
        return p[0, 0].cpu().numpy().astype(np.float32)

    def __call__(self, rgb: np.ndarray) -> Prediction:
        prob = self.probability(rgb)
        mask, frags = postprocess(prob, self.params)
        return Prediction(prob, mask, frags)
