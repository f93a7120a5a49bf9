"""The learned contact mask: run the exported tactile U-Net with numpy, OpenCV and onnxruntime only.

    seg = OnnxContactSegmenter("model.onnx")
    profile = reconstruct(frame, background, contact_mask=seg.predict(frame, background))

The input preparation below is the single definition shared with training
(``training.datamodules.tactile`` imports it), so what the rig feeds the network is what it learned on.
Everything the segmenter needs (input size, channels, mean/std, threshold, expected frame size) comes
from the model's own ONNX ``metadata_props``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from reassembly.tactile.errors import TactileInputError

# Per-channel normalisation of [frame/255, (frame - background)/255]. Fixed constants rather than
# dataset statistics, so a real sensor's frames are normalised exactly as the simulated ones were.
FRAME_MEAN = (0.5, 0.5, 0.5)
FRAME_STD = (0.25, 0.25, 0.25)
DIFF_MEAN = (0.0, 0.0, 0.0)
DIFF_STD = (0.05, 0.05, 0.05)  # shading changes under a press are a few percent of full scale
INPUT_SCALE = "channels 0-2: frame/255; channels 3-5 (if present): (frame - background)/255; then (x - mean)/std"


def default_mean_std(use_difference: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if use_difference:
        return FRAME_MEAN + DIFF_MEAN, FRAME_STD + DIFF_STD
    return FRAME_MEAN, FRAME_STD


def check_frame(img: np.ndarray, name: str, frame_size_hw: Sequence[int] | None = None) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image, optionally of the sensor's frame size; one-line error otherwise."""
    arr = np.asarray(img)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise TactileInputError(f"{name}: expected an (H, W, 3) RGB image, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise TactileInputError(f"{name}: expected uint8 RGB, got {arr.dtype}")
    if frame_size_hw is not None and tuple(arr.shape[:2]) != tuple(frame_size_hw):
        h, w = frame_size_hw
        raise TactileInputError(f"{name}: frame is {arr.shape[1]}x{arr.shape[0]}, the model expects {w}x{h} (W x H)")
    return arr


def resize_pair(
    frame: np.ndarray, background: np.ndarray, size_hw: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Both uint8 frames to float32 [0, 1] at ``size_hw``; area averaging so downsampling does not alias."""
    h, w = int(size_hw[0]), int(size_hw[1])
    out = []
    for img in (frame, background):
        f = np.asarray(img, dtype=np.float32) / 255.0
        if f.shape[:2] != (h, w):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA)
        out.append(f)
    return out[0], out[1]


def stack_channels(
    frame01: np.ndarray, background01: np.ndarray, use_difference: bool, mean: Sequence[float], std: Sequence[float]
) -> np.ndarray:
    """(H, W, 3) float frames in [0, 1] -> normalised network input (C, H, W) float32."""
    chans = [frame01, frame01 - background01] if use_difference else [frame01]
    x = np.concatenate(chans, axis=-1)
    m = np.asarray(mean, np.float32)
    s = np.asarray(std, np.float32)
    if m.shape != (x.shape[-1],) or s.shape != (x.shape[-1],):
        raise ValueError(f"mean/std need {x.shape[-1]} values, got {m.shape[0]} and {s.shape[0]}")
    return np.ascontiguousarray(((x - m) / s).transpose(2, 0, 1), dtype=np.float32)


class OnnxContactSegmenter:
    """Contact mask of a GelSight frame from an exported ``tactile_unet`` ONNX model."""

    def __init__(self, onnx_path: str | Path, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        path = Path(onnx_path)
        if not path.is_file():
            raise TactileInputError(f"{path}: no such ONNX model file")
        try:
            self.session = ort.InferenceSession(str(path), providers=providers or ["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for non-models
            raise TactileInputError(f"{path}: not a loadable ONNX model ({str(e).splitlines()[0][:120]})") from None
        meta: dict[str, Any] = {}
        for k, v in self.session.get_modelmeta().custom_metadata_map.items():
            try:
                meta[k] = json.loads(v)
            except json.JSONDecodeError:
                meta[k] = v
        if "input_size_hw" not in meta or "use_difference" not in meta:
            raise TactileInputError(f"{path}: no tactile U-Net metadata (input_size_hw/use_difference) in the model")
        self.meta = meta
        self.input_hw = tuple(int(v) for v in meta["input_size_hw"])
        self.frame_hw = tuple(int(v) for v in meta["frame_size_hw"]) if meta.get("frame_size_hw") else None
        self.use_difference = bool(meta["use_difference"])
        self.mean, self.std = meta["mean"], meta["std"]
        self.threshold = float(meta.get("threshold", 0.5))
        self.input_name = str(meta.get("input_name", "image"))

    def probability(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """Contact probability (H, W) float32 at the frame's own resolution."""
        f = check_frame(frame, "frame", self.frame_hw)
        b = check_frame(background, "background", self.frame_hw)
        if f.shape != b.shape:
            raise TactileInputError(f"background: shape {b.shape} does not match frame {f.shape}")
        f01, b01 = resize_pair(f, b, self.input_hw)
        x = stack_channels(f01, b01, self.use_difference, self.mean, self.std)[None]
        logits = self.session.run(None, {self.input_name: x})[0][0, 0]
        prob = (1.0 / (1.0 + np.exp(-logits))).astype(np.float32)
        if prob.shape != f.shape[:2]:
            prob = cv2.resize(prob, (f.shape[1], f.shape[0]), interpolation=cv2.INTER_LINEAR)
        return prob

    def predict(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """Boolean contact mask (H, W), thresholded at the exported threshold."""
        return self.probability(frame, background) >= self.threshold

    __call__ = predict
