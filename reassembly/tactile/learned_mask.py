"""The learned contact mask: run the exported tactile U-Net with numpy, OpenCV and onnxruntime only.

    seg = OnnxContactSegmenter("model.onnx")
    profile = reconstruct(frame, background, contact_mask=seg.predict(frame, background))

The input preparation and output decoding are the contact U-Net's I/O contract
(``core.contracts.contact``), shared with training (``training.datamodules.tactile`` imports it through
this module), so what the rig feeds the network is what it learned on. Everything the segmenter needs
(input size, channels, mean/std, threshold, expected frame size) comes from the model's own ONNX
``metadata_props``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.contracts import ContactContract, ContractError, decode_metadata

# The input preparation is the contact U-Net's I/O contract (core.contracts.contact); re-exported here for
# training.datamodules.tactile and older callers.
from core.contracts.contact import (  # noqa: F401
    DIFF_MEAN,
    DIFF_STD,
    FRAME_MEAN,
    FRAME_STD,
    INPUT_SCALE,
    default_mean_std,
    resize_pair,
    stack_channels,
)
from reassembly.tactile.errors import TactileInputError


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
        meta = decode_metadata(self.session.get_modelmeta().custom_metadata_map)
        if "input_size_hw" not in meta or "use_difference" not in meta:
            raise TactileInputError(f"{path}: no tactile U-Net metadata (input_size_hw/use_difference) in the model")
        try:
            self.contract = ContactContract.from_metadata(meta, str(path))
        except ContractError as e:
            raise TactileInputError(str(e)) from None
        c = self.contract
        self.meta = meta
        self.input_hw, self.frame_hw, self.use_difference = c.input_size_hw, c.frame_size_hw, c.use_difference
        self.mean, self.std, self.threshold, self.input_name = c.mean, c.std, c.threshold, c.input_name

    def probability(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """Contact probability (H, W) float32 at the frame's own resolution."""
        f = check_frame(frame, "frame", self.frame_hw)
        b = check_frame(background, "background", self.frame_hw)
        if f.shape != b.shape:
            raise TactileInputError(f"background: shape {b.shape} does not match frame {f.shape}")
        x = self.contract.preprocess(f, b)
        logits = self.session.run(None, {self.input_name: x})[0]
        return self.contract.probability_from_logits(logits, f.shape[:2])

    def predict(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """Boolean contact mask (H, W), thresholded at the exported threshold."""
        return self.contract.decode(self.probability(frame, background))

    __call__ = predict
