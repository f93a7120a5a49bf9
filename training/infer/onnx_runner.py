"""Run an exported model with ONNX Runtime: numpy + cv2 + onnxruntime only (no torch), as on the rig.

Preprocessing, threshold and post-processing all come from the model's own metadata_props.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from training.errors import TransFragInputError, check_postprocess
from training.postprocess import Fragment, PostprocessParams, postprocess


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
        raw = self.session.get_modelmeta().custom_metadata_map
        self.meta: dict[str, Any] = {}
        for k, v in raw.items():
            try:
                self.meta[k] = json.loads(v)
            except json.JSONDecodeError:
                self.meta[k] = v
        missing = [k for k in ("input_size_hw", "mean", "std", "postprocess") if k not in self.meta]
        if missing:
            raise TransFragInputError(f"segmenter {path}: metadata lacks {missing} (export it with training.export)")
        try:
            self.h, self.w = (int(v) for v in self.meta["input_size_hw"])
            self.mean = np.asarray(self.meta["mean"], np.float32).reshape(1, 3, 1, 1)
            self.std = np.asarray(self.meta["std"], np.float32).reshape(1, 3, 1, 1)
            self.params = PostprocessParams.from_dict(self.meta["postprocess"])
        except (TypeError, ValueError) as e:
            raise TransFragInputError(f"segmenter {path}: malformed metadata ({e})") from None
        check_postprocess(self.params.to_dict(), f"segmenter {path}: postprocess")

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) -> probability (H, W) at the original size."""
        x = cv2.resize(rgb, (self.w, self.h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        x = (x.transpose(2, 0, 1)[None] - self.mean) / self.std
        logits = self.session.run(None, {self.meta.get("input_name", "image"): x.astype(np.float32)})[0]
        prob = 1.0 / (1.0 + np.exp(-logits[0, 0]))
        return cv2.resize(prob, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Fragment]]:
        return postprocess(self.probability(rgb), self.params)
