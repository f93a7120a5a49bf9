"""The tactile contact U-Net's I/O contract: GelSight frame + its no-contact background -> contact mask.

    input    two RGB uint8 frames of the same sensor (``frame_size_hw`` when the export names one)
    resize   each to ``input_size_hw``, as float32 x / 255, with INTER_AREA (no aliasing when shrinking)
    stack    channels 0-2 frame, 3-5 (``use_difference``) frame - background; (x - mean) / std per channel;
             (1, C, h, w) float32
    output   logits (N, 1, h, w); probability = sigmoid, resized back with INTER_LINEAR; mask = p >= threshold

Older exports (no ``io_contract``) carried ``input_size_hw``, ``use_difference``, ``mean`` and ``std``
(required); a missing ``threshold`` reads as 0.5 and ``input_name`` as "image", what the rig used then.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from core.contracts.base import CONTRACT_KEY, ContractError, Reader, check_contract_kind, check_image

KIND, VERSION = "contact", 1
# Per-channel normalisation of [frame/255, (frame - background)/255]. Fixed constants rather than
# dataset statistics, so a real sensor's frames are normalised exactly as the simulated ones were.
FRAME_MEAN = (0.5, 0.5, 0.5)
FRAME_STD = (0.25, 0.25, 0.25)
DIFF_MEAN = (0.0, 0.0, 0.0)
DIFF_STD = (0.05, 0.05, 0.05)  # shading changes under a press are a few percent of full scale
INPUT_SCALE = "channels 0-2: frame/255; channels 3-5 (if present): (frame - background)/255; then (x - mean)/std"
LEGACY_DEFAULTS: dict[str, Any] = {"threshold": 0.5, "input_name": "image", "output_name": "logits"}


def default_mean_std(use_difference: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if use_difference:
        return FRAME_MEAN + DIFF_MEAN, FRAME_STD + DIFF_STD
    return FRAME_MEAN, FRAME_STD


def resize_pair(frame: np.ndarray, background: np.ndarray, size_hw: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Both uint8 frames to float32 [0, 1] at ``size_hw``; area averaging so downsampling does not alias."""
    h, w = int(size_hw[0]), int(size_hw[1])
    out = []
    for img in (frame, background):
        f = np.asarray(img, dtype=np.float32) / 255.0
        if f.shape[:2] != (h, w):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA)
        out.append(f)
    return out[0], out[1]


def stack_channels(frame01: np.ndarray, background01: np.ndarray, use_difference: bool, mean: Sequence[float],
                   std: Sequence[float]) -> np.ndarray:
    """(H, W, 3) float frames in [0, 1] -> normalised network input (C, H, W) float32."""
    chans = [frame01, frame01 - background01] if use_difference else [frame01]
    x = np.concatenate(chans, axis=-1)
    m = np.asarray(mean, np.float32)
    s = np.asarray(std, np.float32)
    if m.shape != (x.shape[-1],) or s.shape != (x.shape[-1],):
        raise ValueError(f"mean/std need {x.shape[-1]} values, got {m.shape[0]} and {s.shape[0]}")
    return np.ascontiguousarray(((x - m) / s).transpose(2, 0, 1), dtype=np.float32)


@dataclass(frozen=True)
class ContactContract:
    input_size_hw: tuple[int, int]
    use_difference: bool
    mean: tuple[float, ...]
    std: tuple[float, ...]
    threshold: float = 0.5
    frame_size_hw: tuple[int, int] | None = None
    input_name: str = "image"
    output_name: str = "logits"

    def __post_init__(self) -> None:
        ContactContract.from_metadata(self.to_metadata(), "contact contract")

    @property
    def in_channels(self) -> int:
        return 6 if self.use_difference else 3

    def to_metadata(self) -> dict[str, Any]:
        return {CONTRACT_KEY: f"{KIND}/{VERSION}", "input_name": self.input_name, "output_name": self.output_name,
                "input_size_hw": list(self.input_size_hw),
                "frame_size_hw": list(self.frame_size_hw) if self.frame_size_hw else None,
                "use_difference": self.use_difference, "in_channels": self.in_channels, "channel_order": "RGB",
                "input_scale": INPUT_SCALE, "resize": "area", "mean": list(self.mean), "std": list(self.std),
                "output": "logits (N,1,H,W); sigmoid, resized back (linear); mask = p >= threshold",
                "threshold": self.threshold}

    @classmethod
    def from_metadata(cls, meta: dict[str, Any], where: str) -> ContactContract:
        r = Reader(meta, where)
        full = check_contract_kind(meta, KIND, VERSION, where)
        for key in ("input_size_hw", "use_difference", "mean", "std"):
            r.require(key, "not a tactile U-Net export (training/train_tactile.py)")
        get = (lambda k: meta.get(k)) if full else (lambda k: meta.get(k, LEGACY_DEFAULTS[k]))
        rr = Reader({k: get(k) for k in LEGACY_DEFAULTS}, where)
        use_diff = r.flag("use_difference")
        c = 6 if use_diff else 3
        if r.has("in_channels") and r.positive_int("in_channels") != c:
            raise r.fail("in_channels", f"{c} with use_difference={use_diff}")
        obj = object.__new__(cls)
        vals = {"input_size_hw": r.size_hw("input_size_hw"), "use_difference": use_diff,
                "mean": r.floats("mean", c), "std": r.floats("std", c, positive=True),
                "threshold": rr.number("threshold", 0.0, 1.0, lo_open=True),
                "frame_size_hw": r.size_hw("frame_size_hw") if r.has("frame_size_hw") else None,
                "input_name": rr.text("input_name"), "output_name": rr.text("output_name")}
        for k, v in vals.items():
            object.__setattr__(obj, k, v)
        return obj

    def check_pair(self, frame: np.ndarray, background: np.ndarray) -> None:
        check_image(frame, "frame")
        check_image(background, "background")
        if self.frame_size_hw is not None and frame.shape[:2] != self.frame_size_hw:
            h, w = self.frame_size_hw
            raise ContractError(f"frame: frame is {frame.shape[1]}x{frame.shape[0]}, the model expects {w}x{h} (W x H)")
        if frame.shape != background.shape:
            raise ContractError(f"background: shape {background.shape} does not match frame {frame.shape}")

    def preprocess(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """(frame, background) uint8 -> (1, C, h, w) float32."""
        self.check_pair(frame, background)
        f01, b01 = resize_pair(frame, background, self.input_size_hw)
        return stack_channels(f01, b01, self.use_difference, self.mean, self.std)[None]

    def probability_from_logits(self, logits: np.ndarray, frame_hw: tuple[int, int]) -> np.ndarray:
        z = np.asarray(logits)
        if z.ndim != 4 or z.shape[1] != 1:
            raise ContractError(f"contact output: expected logits (N, 1, H, W), got {tuple(z.shape)}")
        prob = (1.0 / (1.0 + np.exp(-z[0, 0].astype(np.float64)))).astype(np.float32)
        if prob.shape != tuple(frame_hw):
            prob = cv2.resize(prob, (int(frame_hw[1]), int(frame_hw[0])), interpolation=cv2.INTER_LINEAR)
        return prob

    def decode(self, prob: np.ndarray) -> np.ndarray:
        """Probability at the frame's size -> bool contact mask."""
        return np.asarray(prob) >= self.threshold
