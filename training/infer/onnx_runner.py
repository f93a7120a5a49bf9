"""Run an exported segmenter with ONNX Runtime: numpy + cv2 + onnxruntime only (no torch), as on the rig.

Preprocessing, threshold and post-processing all come from the model's own metadata_props, read as its
I/O contract (core.contracts.segmenter).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from core.contracts import ContractError, SegmenterContract, decode_metadata
from core.postprocess import Fragment, PostprocessParams
from training.errors import TransFragInputError, check_postprocess


class OnnxSegmenter:
    def __init__(self, onnx_path: str | Path, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        path = Path(onnx_path).expanduser()
        if not path.is_file():
            raise TransFragInputError(f"segmenter {path}: no such file")
        try:
            self.session = ort.InferenceSession(str(path), providers=providers or ["CPUExecutionProvider"])
        except Exception as e:  # noqa: BLE001 - onnxruntime raises its own pybind error types for bad files
            first = (str(e).strip().splitlines() or [type(e).__name__])[0][:160]
            raise TransFragInputError(f"segmenter {path}: not a loadable ONNX model ({first})") from None
        self.meta = decode_metadata(self.session.get_modelmeta().custom_metadata_map)
        try:
            self.contract = SegmenterContract.from_metadata(self.meta, f"segmenter {path}")
        except ContractError as e:
            raise TransFragInputError(str(e)) from None
        self.h, self.w = self.contract.input_size_hw
        check_postprocess(self.params.to_dict(), f"segmenter {path}: postprocess")

    @property
    def params(self) -> PostprocessParams:
        return self.contract.postprocess

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> probability (H, W) at the original size."""
        c = self.contract
        try:
            logits = self.session.run([c.output_name], {c.input_name: c.preprocess(rgb)})[0]
            return c.probability_from_logits(logits, rgb.shape[:2])
        except ContractError as e:
            raise TransFragInputError(str(e)) from None

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Fragment]]:
        return self.contract.decode(self.probability(rgb))
