"""Image -> probability -> mask, fragments (contours, longest-chord points) with a PyTorch model.

Pre- and post-processing are the segmenter's I/O contract (core.contracts.segmenter), the same code the
rig runs behind ONNX Runtime; only the network in between is PyTorch here.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from core.contracts import ContractError, SegmenterContract
from core.postprocess import Fragment, PostprocessParams
from training.checkpoint_io import model_from_checkpoint, sha256_file
from training.datamodules.transforms import IMAGENET_MEAN, IMAGENET_STD
from training.errors import TransFragInputError, check_postprocess
from training.infer.contracts import segmenter_contract
from training.infer.tta import tta_predict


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
        try:
            self.contract = SegmenterContract((self.img_size, self.img_size), tuple(mean), tuple(std),
                                              params or PostprocessParams())
        except ContractError as e:
            raise TransFragInputError(str(e)) from None
        self.source: dict[str, Any] = {}

    @property
    def params(self) -> PostprocessParams:
        return self.contract.postprocess

    @params.setter
    def params(self, value: PostprocessParams) -> None:  # predict --threshold overrides the stored one
        from dataclasses import replace

        self.contract = replace(self.contract, postprocess=value)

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
        # The checkpoint's own contract, built by the function the exporter writes into the ONNX metadata.
        p.contract = segmenter_contract(hp, pp, f"checkpoint={path}")
        p.source = {"checkpoint": str(path), "sha256": sha256_file(path), "seed": hp.get("seed")}
        return p

    def preprocess(self, rgb: np.ndarray) -> torch.Tensor:
        try:
            return torch.from_numpy(self.contract.preprocess(rgb)).to(self.device)
        except ContractError as e:
            raise TransFragInputError(str(e)) from None

    @torch.no_grad()
    def probability(self, rgb: np.ndarray) -> np.ndarray:
        x = self.preprocess(rgb)
        p = tta_predict(self.net, x) if self.tta else torch.sigmoid(self.net(x))
        return self.contract.resize_probability(p[0, 0].cpu().numpy().astype(np.float32), rgb.shape[:2])

    def __call__(self, rgb: np.ndarray) -> Prediction:
        prob = self.probability(rgb)
        mask, frags = self.contract.decode(prob)
        return Prediction(prob, mask, frags)
