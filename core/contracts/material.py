"""The material classifier's I/O contract: full frame + fragment mask (+ GelSight frames) -> label.

    visual   the whole RGB uint8 camera frame and the fragment's (H, W) bool mask; the square around the
             mask's box, enlarged by ``crop_margin`` of the box's longer side on each side (at least
             ``min_crop_side`` px; outside the frame is black), optionally with the background blacked out
             (``mask_background``), resized to ``visual_size`` (INTER_AREA down, INTER_LINEAR up)
    tactile  a GelSight RGB uint8 frame, centre-cropped to a square, resized to ``tactile_size``
    scale    x / 255, then (x - mean) / std per channel, RGB, (3, S, S) float32
    inputs   ``input_names`` among visual, tactile, has_tactile (1 = a real frame, 0 = none: the fused
             model's visual-only path); several tactile frames are averaged in probability space
    output   logits (N, C) in ``class_names`` order; probabilities = softmax; label = argmax

The margin is part of the contract because training cropped with it: a rig that cuts the tight box
shows the network fragments larger than it ever saw (issue 14).  Older exports (no ``io_contract``)
did not write ``crop_margin``; the margin they were trained with cannot be known, so they are refused
with a one-line error that says to re-export (the checkpoint's data_meta has it).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from core.contracts.base import CONTRACT_KEY, ContractError, Reader, check_contract_kind, check_image

KIND, VERSION = "material", 1
INPUT_SETS = {"fused": ("visual", "tactile", "has_tactile"), "visual": ("visual",), "tactile": ("tactile",)}
MIN_CROP_SIDE = 16  # a smaller square carries no usable texture and makes the resize degenerate
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
TACTILE_MEAN = (0.5, 0.5, 0.5)  # GelSight frames are not natural images: a neutral normalisation
TACTILE_STD = (0.5, 0.5, 0.5)


# --------------------------------------------------------------------------- geometry (shared with training)


def square_box(bbox: Sequence[int], margin: float, min_side: int = MIN_CROP_SIDE) -> tuple[int, int, int]:
    """(x0, y0, side) of a square centred on ``bbox`` = [x, y, w, h], enlarged by ``margin`` per side.

    Square so that the later resize keeps the fragment's aspect ratio; the margin keeps a little of the
    surroundings, whose refraction through the fragment is itself a material cue.
    """
    x, y, w, h = (int(v) for v in bbox)
    side = max(int(round(max(w, h) * (1.0 + 2.0 * margin))), min_side)
    cx, cy = x + w / 2.0, y + h / 2.0
    return int(round(cx - side / 2.0)), int(round(cy - side / 2.0)), side


def crop_square(image: np.ndarray, x0: int, y0: int, side: int) -> np.ndarray:
    """The square [y0, y0+side) x [x0, x0+side); parts outside the image are black."""
    h, w = image.shape[:2]
    out = np.zeros((side, side, *image.shape[2:]), image.dtype)
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + side, w), min(y0 + side, h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out


def mask_bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """[x, y, w, h] of a non-empty (H, W) mask."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise ContractError("mask: the fragment mask is empty")
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def crop_fragment(image: np.ndarray, mask: np.ndarray, size: int, margin: float = 0.1,
                  mask_background: bool = False, min_side: int = MIN_CROP_SIDE) -> np.ndarray:
    """Crop one fragment around its (H, W) bool mask into a ``size`` x ``size`` uint8 RGB image."""
    mask = np.asarray(mask).astype(bool)
    if mask.shape != image.shape[:2]:
        raise ContractError(f"mask: shape {mask.shape} does not match the frame's {image.shape[:2]}")
    bbox = mask_bbox(mask)
    img = np.where(mask[..., None], image, 0).astype(np.uint8) if mask_background else image
    x0, y0, side = square_box(bbox, margin, min_side)
    return resize_square(crop_square(img, x0, y0, side), size)


def resize_square(image: np.ndarray, size: int) -> np.ndarray:
    """Pad (black, centred) to a square, then resize to ``size``: INTER_AREA down, INTER_LINEAR up."""
    h, w = image.shape[:2]
    if h != w:
        side = max(h, w)
        image = crop_square(image, (w - side) // 2, (h - side) // 2, side)
    if image.shape[0] == size:
        return np.ascontiguousarray(image)
    interp = cv2.INTER_AREA if image.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=interp)


def center_square(image: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop to a square (the press is centred on the gel) and resize to ``size``."""
    h, w = image.shape[:2]
    side = min(h, w)
    sq = image[(h - side) // 2 : (h - side) // 2 + side, (w - side) // 2 : (w - side) // 2 + side]
    interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return np.ascontiguousarray(sq) if side == size else cv2.resize(sq, (size, size), interpolation=interp)


def normalize(image_u8: np.ndarray, mean: Sequence[float], std: Sequence[float]) -> np.ndarray:
    """(H, W, 3) uint8 -> (3, H, W) float32, scaled to [0, 1] then (x - mean) / std."""
    x = image_u8.astype(np.float32).transpose(2, 0, 1) / 255.0
    return (x - np.asarray(mean, np.float32)[:, None, None]) / np.asarray(std, np.float32)[:, None, None]


def softmax(logits: np.ndarray) -> np.ndarray:
    z = np.asarray(logits, np.float64)
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


# --------------------------------------------------------------------------- the contract


@dataclass(frozen=True)
class MaterialContract:
    variant: str
    class_names: tuple[str, ...]
    crop_margin: float
    visual_size: int = 224
    tactile_size: int = 128
    visual_mean: tuple[float, ...] = IMAGENET_MEAN
    visual_std: tuple[float, ...] = IMAGENET_STD
    tactile_mean: tuple[float, ...] = TACTILE_MEAN
    tactile_std: tuple[float, ...] = TACTILE_STD
    mask_background: bool = False
    min_crop_side: int = MIN_CROP_SIDE
    output_name: str = "logits"

    def __post_init__(self) -> None:
        MaterialContract.from_metadata(self.to_metadata(), "material contract")

    @property
    def input_names(self) -> tuple[str, ...]:
        return INPUT_SETS[self.variant]

    def to_metadata(self) -> dict[str, Any]:
        """Every contract parameter, for the ONNX ``metadata_props`` (see core.contracts.base)."""
        return {CONTRACT_KEY: f"{KIND}/{VERSION}", "variant": self.variant, "class_names": list(self.class_names),
                "input_names": list(self.input_names), "output_name": self.output_name,
                "output": "logits (N, C) in class_names order; probabilities = softmax(logits)",
                "channel_order": "RGB", "input_scale": "uint8/255 then (x-mean)/std",
                "visual_size": self.visual_size, "tactile_size": self.tactile_size,
                "visual_mean": list(self.visual_mean), "visual_std": list(self.visual_std),
                "tactile_mean": list(self.tactile_mean), "tactile_std": list(self.tactile_std),
                "crop_margin": self.crop_margin, "mask_background": self.mask_background,
                "min_crop_side": self.min_crop_side,
                "visual_preprocess": "square around the mask's box, enlarged by crop_margin per side (black "
                                     "outside the frame), resized to visual_size",
                "tactile_preprocess": "GelSight RGB frame, centre-cropped to a square, resized to tactile_size",
                "has_tactile": "fused only: 1 = a real frame, 0 = missing (tactile features zeroed)"}

    @classmethod
    def from_metadata(cls, meta: dict[str, Any], where: str) -> MaterialContract:
        r = Reader(meta, where)
        full = check_contract_kind(meta, KIND, VERSION, where)
        if not full:
            hint = ("not a training/export_material.py export" if not r.has("class_names") else
                    "exported before the I/O contract: the crop margin it was trained with is unknown; "
                    "re-export it with python -m training.export_material --checkpoint CKPT")
            for key in ("variant", "class_names", "crop_margin"):
                r.require(key, hint)
        variant = r.choice("variant", tuple(INPUT_SETS))
        names = r.strings("class_names", 2)
        if len(set(names)) != len(names):
            raise r.fail("class_names", "distinct names")
        if full and tuple(meta.get("input_names") or ()) != INPUT_SETS[variant]:
            raise r.fail("input_names", f"{list(INPUT_SETS[variant])} for variant {variant!r}")
        obj = object.__new__(cls)
        vals = {"variant": variant, "class_names": names, "crop_margin": r.number("crop_margin", 0.0, 2.0),
                "visual_size": r.positive_int("visual_size"), "tactile_size": r.positive_int("tactile_size"),
                "visual_mean": r.floats("visual_mean", 3), "visual_std": r.floats("visual_std", 3, positive=True),
                "tactile_mean": r.floats("tactile_mean", 3),
                "tactile_std": r.floats("tactile_std", 3, positive=True),
                "mask_background": r.flag("mask_background") if (full or r.has("mask_background")) else False,
                "min_crop_side": r.positive_int("min_crop_side") if full else MIN_CROP_SIDE,
                "output_name": r.text("output_name") if (full or r.has("output_name")) else "logits"}
        for k, v in vals.items():
            object.__setattr__(obj, k, v)
        return obj

    # ------------------------------------------------------------------ inputs
    def visual_crop(self, frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The (visual_size, visual_size, 3) uint8 crop training fed for this fragment."""
        return crop_fragment(check_image(frame, "frame"), mask, self.visual_size, self.crop_margin,
                             self.mask_background, self.min_crop_side)

    def visual_input(self, frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Full frame + fragment mask -> (3, S, S) float32."""
        return normalize(self.visual_crop(frame, mask), self.visual_mean, self.visual_std)

    def tactile_input(self, frame: np.ndarray, name: str = "tactile") -> np.ndarray:
        """A GelSight frame -> (3, T, T) float32."""
        return normalize(center_square(check_image(frame, name), self.tactile_size), self.tactile_mean,
                         self.tactile_std)

    def feeds(self, frame: np.ndarray | None, mask: np.ndarray | None,
              tactile_frames: Sequence[np.ndarray] = ()) -> dict[str, np.ndarray]:
        """The graph's inputs, batched: one row per tactile frame (one row without any)."""
        frames = list(tactile_frames)
        if "tactile" in self.input_names and not frames and "has_tactile" not in self.input_names:
            raise ContractError(f"tactile: the {self.variant} material model needs at least one GelSight frame")
        if "visual" in self.input_names and (frame is None or mask is None):
            raise ContractError(f"frame: the {self.variant} material model needs the camera frame and the mask")
        n = max(len(frames), 1) if "tactile" in self.input_names else 1
        out: dict[str, np.ndarray] = {}
        if "visual" in self.input_names:
            out["visual"] = np.repeat(self.visual_input(frame, mask)[None], n, axis=0)  # type: ignore[arg-type]
        if "tactile" in self.input_names:
            t = self.tactile_size
            out["tactile"] = (np.stack([self.tactile_input(f, f"tactile[{k}]") for k, f in enumerate(frames)])
                              if frames else np.zeros((1, 3, t, t), np.float32))
        if "has_tactile" in self.input_names:
            out["has_tactile"] = np.full((n,), 1.0 if frames else 0.0, np.float32)
        return out

    # ------------------------------------------------------------------ output
    def decode(self, logits: np.ndarray) -> tuple[str, np.ndarray]:
        """(N, C) logits (one row per tactile frame) -> (label, (C,) mean probabilities)."""
        z = np.asarray(logits)
        if z.ndim != 2 or z.shape[1] != len(self.class_names):
            raise ContractError(f"material output: expected logits (N, {len(self.class_names)}), got {z.shape}")
        # Mean of per-frame probabilities: each press is an independent look at the same surface.
        p = softmax(z).mean(axis=0).astype(np.float32)
        return self.class_names[int(np.argmax(p))], p
