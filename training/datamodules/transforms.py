"""Joint image/mask augmentations built on torchvision.transforms.v2 (masks stay nearest-neighbour)."""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torchvision import tv_tensors
from torchvision.transforms import v2

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def build_transform(
    img_size: int,
    train: bool,
    rotation_deg: float = 15.0,
    crop_scale: Sequence[float] = (0.6, 1.0),
    hflip: float = 0.5,
    vflip: float = 0.5,
    brightness: float = 0.3,
    contrast: float = 0.3,
    hue: float = 0.05,
    blur_p: float = 0.3,
    blur_sigma: Sequence[float] = (0.1, 1.5),
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
) -> Callable[[np.ndarray, np.ndarray], tuple[torch.Tensor, torch.Tensor]]:
    """Return ``f(rgb_uint8_hwc, mask_bool_hw) -> (float CHW normalized, float 1HW in {0,1})``.

    Train: geometric (random resized crop, flips, rotation) then photometric (brightness, contrast,
    hue, Gaussian blur). Eval: a plain resize to ``img_size`` (Swin's input size is fixed).
    """
    size = [int(img_size), int(img_size)]
    if train:
        ops: list[v2.Transform] = [
            v2.RandomResizedCrop(size, scale=tuple(crop_scale), antialias=True),
            v2.RandomHorizontalFlip(hflip),
            v2.RandomVerticalFlip(vflip),
        ]
        if rotation_deg > 0:
            ops.append(v2.RandomRotation(rotation_deg))
        ops.append(v2.ColorJitter(brightness=brightness, contrast=contrast, hue=hue))
        if blur_p > 0:
            ops.append(v2.RandomApply([v2.GaussianBlur(5, sigma=tuple(blur_sigma))], p=blur_p))
    else:
        ops = [v2.Resize(size, antialias=True)]
    ops += [v2.ToDtype(torch.float32, scale=True), v2.Normalize(list(mean), list(std))]
    pipe = v2.Compose(ops)

    def apply(image: np.ndarray, mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        img = tv_tensors.Image(torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1))
        msk = tv_tensors.Mask(torch.from_numpy(np.ascontiguousarray(mask, dtype=np.uint8))[None])
        img_t, msk_t = pipe(img, msk)
        return img_t.as_subclass(torch.Tensor), (msk_t.as_subclass(torch.Tensor) > 0).float()

    return apply
