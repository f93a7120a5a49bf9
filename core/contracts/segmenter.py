"""The segmenter's I/O contract: raw RGB frame -> network input, logits -> probability -> mask + fragments.

    input   RGB uint8 (H, W, 3), the whole camera frame (no crop)
    resize  to ``input_size_hw`` with OpenCV (INTER_AREA, on uint8)
    scale   x / 255, then (x - mean) / std per channel, in ``channel_order``; layout (1, 3, h, w) float32
    output  ``output_name``: logits (N, 1, h, w); probability = sigmoid(logits), resized back to (H, W)
            with INTER_LINEAR
    decode  core.postprocess with ``postprocess`` (its ``threshold`` is the mask threshold)

Older exports (no ``io_contract`` key) carried ``input_size_hw``, ``mean``, ``std`` and ``postprocess``;
those stay required.  What they did not write is read with :data:`LEGACY_DEFAULTS`, the values the
exporter and the rig used at the time, so an old export runs as it always did.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np

from core.contracts.base import CONTRACT_KEY, ContractError, Reader, check_contract_kind, check_image
from core.postprocess import Fragment, PostprocessParams, postprocess

KIND, VERSION = "segmenter", 1
RESIZES = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR}
LEGACY_DEFAULTS: dict[str, Any] = {"input_name": "image", "output_name": "logits", "channel_order": "RGB",
                                   "resize": "area", "output_resize": "linear"}


@dataclass(frozen=True)
class SegmenterContract:
    input_size_hw: tuple[int, int]
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    postprocess: PostprocessParams = field(default_factory=PostprocessParams)
    channel_order: str = "RGB"
    resize: str = "area"
    output_resize: str = "linear"
    input_name: str = "image"
    output_name: str = "logits"

    def __post_init__(self) -> None:
        # Validation by the same reader as the metadata, so a contract built in code obeys the same rules.
        SegmenterContract.from_metadata({**self.to_metadata()}, "segmenter contract")

    @property
    def threshold(self) -> float:
        return self.postprocess.threshold

    # ------------------------------------------------------------------ metadata
    def to_metadata(self) -> dict[str, Any]:
        """Every contract parameter, for the ONNX ``metadata_props`` (see core.contracts.base)."""
        return {CONTRACT_KEY: f"{KIND}/{VERSION}", "input_name": self.input_name, "output_name": self.output_name,
                "input_size_hw": list(self.input_size_hw), "channel_order": self.channel_order,
                "resize": self.resize, "input_scale": "uint8/255 then (x-mean)/std",
                "mean": list(self.mean), "std": list(self.std), "output": "logits (N,1,H,W); sigmoid",
                "output_resize": self.output_resize, "threshold": self.threshold,
                "postprocess": self.postprocess.to_dict()}

    @classmethod
    def from_metadata(cls, meta: dict[str, Any], where: str) -> SegmenterContract:
        r = Reader(meta, where)
        full = check_contract_kind(meta, KIND, VERSION, where)
        hint = "not a training/export.py segmenter export"
        for key in ("input_size_hw", "mean", "std", "postprocess"):
            r.require(key, hint)
        get = (lambda k: meta.get(k)) if full else (lambda k: meta.get(k, LEGACY_DEFAULTS[k]))
        rr = Reader({k: get(k) for k in LEGACY_DEFAULTS}, where)
        pp_raw = meta["postprocess"]
        if not isinstance(pp_raw, dict):
            raise r.fail("postprocess", "a mapping of core.postprocess.PostprocessParams fields")
        try:
            pp = PostprocessParams.from_dict(pp_raw)
        except (TypeError, ValueError) as e:
            raise ContractError(f"{where}: metadata 'postprocess': {e}") from None
        if not (np.isfinite(pp.threshold) and 0.0 < pp.threshold < 1.0):
            raise ContractError(f"{where}: metadata 'postprocess.threshold' must lie in (0, 1), got {pp.threshold!r}")
        if r.has("threshold") and r.number("threshold", 0.0, 1.0) != pp.threshold:
            # Two thresholds that disagree: which one evaluation used cannot be known, so refuse.
            raise ContractError(f"{where}: metadata 'threshold' {meta['threshold']!r} differs from "
                                f"'postprocess.threshold' {pp.threshold!r}")
        obj = object.__new__(cls)
        vals = {"input_size_hw": r.size_hw("input_size_hw"), "mean": r.floats("mean", 3),
                "std": r.floats("std", 3, positive=True), "postprocess": pp,
                "channel_order": rr.choice("channel_order", ("RGB", "BGR")),
                "resize": rr.choice("resize", tuple(RESIZES)), "output_resize": rr.choice("output_resize",
                                                                                           tuple(RESIZES)),
                "input_name": rr.text("input_name"), "output_name": rr.text("output_name")}
        for k, v in vals.items():  # frozen dataclass, validated already: skip __post_init__
            object.__setattr__(obj, k, v)
        return obj

    # ------------------------------------------------------------------ input
    def preprocess(self, rgb: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> (1, 3, h, w) float32 network input."""
        rgb = check_image(rgb, "image")
        h, w = self.input_size_hw
        x = cv2.resize(rgb, (w, h), interpolation=RESIZES[self.resize]) if rgb.shape[:2] != (h, w) else rgb
        if self.channel_order == "BGR":
            x = x[..., ::-1]
        x = x.astype(np.float32) / 255.0
        x = (x - np.asarray(self.mean, np.float32)) / np.asarray(self.std, np.float32)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)

    # ------------------------------------------------------------------ output
    def check_logits(self, logits: np.ndarray) -> np.ndarray:
        a = np.asarray(logits)
        if a.ndim != 4 or a.shape[1] != 1:
            raise ContractError(f"segmenter output: expected logits of shape (N, 1, H, W), got {tuple(a.shape)}")
        return a

    def probability_from_logits(self, logits: np.ndarray, frame_hw: tuple[int, int]) -> np.ndarray:
        """(1, 1, h, w) logits -> (H, W) float32 probability at the frame's size."""
        z = self.check_logits(logits)[0, 0].astype(np.float64)
        return self.resize_probability((1.0 / (1.0 + np.exp(-z))).astype(np.float32), frame_hw)

    def resize_probability(self, prob: np.ndarray, frame_hw: tuple[int, int]) -> np.ndarray:
        """A probability map at the network's size -> the frame's size (H, W)."""
        prob = np.asarray(prob, np.float32)
        if prob.shape == tuple(frame_hw):
            return prob
        return cv2.resize(prob, (int(frame_hw[1]), int(frame_hw[0])), interpolation=RESIZES[self.output_resize])

    def decode(self, prob: np.ndarray) -> tuple[np.ndarray, list[Fragment]]:
        """Probability at the frame's size -> (clean mask, fragments with interaction points)."""
        return postprocess(prob, self.postprocess)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
