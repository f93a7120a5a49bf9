"""Run exported models with ONNX Runtime.  No torch: this is what the rig loads.

Segmenter metadata (ONNX ``metadata_props``, JSON-encoded values) follows training/export.py:
``input_name`` (default "image"), ``input_size_hw`` [H, W], ``mean`` / ``std`` (RGB, on x/255),
``threshold``, ``postprocess`` (training.postprocess.PostprocessParams fields); the output is
logits (N, 1, H, W).  The batch axis is dynamic.

Classifier metadata: training/export_material.py's keys (see OnnxClassifier); a simpler fallback
for other models: ``classes``, ``input_size_hw``, ``mean``, ``std``, inputs ``image`` (visual
crop) and optionally ``tactile``; output logits (N, C).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _session(path: str | Path, providers: list[str] | None) -> Any:
    import onnxruntime as ort

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"models: {p} does not exist (export it with training/export.py)")
    return ort.InferenceSession(str(p), providers=providers or ["CPUExecutionProvider"])


def read_metadata(session: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in session.get_modelmeta().custom_metadata_map.items():
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _prep(rgb: np.ndarray, hw: tuple[int, int], mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    x = cv2.resize(rgb, (hw[1], hw[0]), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    return ((x.transpose(2, 0, 1) - mean[:, None, None]) / std[:, None, None])[None].astype(np.float32)


class OnnxSegmenter:
    """Exported TransFragNet: RGB -> probability map -> fragments with interaction points."""

    def __init__(self, path: str | Path, providers: list[str] | None = None) -> None:
        self.session = _session(path, providers)
        self.meta = read_metadata(self.session)
        if "input_size_hw" not in self.meta:
            raise ValueError(f"models.segmenter: {path} has no 'input_size_hw' metadata "
                             "(not a training/export.py model)")
        self.hw = tuple(int(v) for v in self.meta["input_size_hw"])
        self.mean = np.asarray(self.meta.get("mean", IMAGENET_MEAN), np.float32)
        self.std = np.asarray(self.meta.get("std", IMAGENET_STD), np.float32)
        self.input_name = self.meta.get("input_name", self.session.get_inputs()[0].name)
        pp = dict(self.meta.get("postprocess") or {})
        if "threshold" in self.meta and self.meta["threshold"] is not None:
            pp["threshold"] = float(self.meta["threshold"])
        self.postprocess_params = pp

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        logits = self.session.run(None, {self.input_name: _prep(rgb, self.hw, self.mean, self.std)})[0]
        prob = 1.0 / (1.0 + np.exp(-logits[0, 0].astype(np.float64)))
        return cv2.resize(prob.astype(np.float32), (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Any]]:
        """(clean mask, fragments) with training.postprocess (numpy/OpenCV only)."""
        from training.postprocess import PostprocessParams, postprocess

        return postprocess(self.probability(rgb), PostprocessParams.from_dict(self.postprocess_params))


def _square(rgb: np.ndarray, pad: bool) -> np.ndarray:
    """Pad (black) or centre-crop to a square, as training/export_material.py describes its inputs."""
    h, w = rgb.shape[:2]
    if pad:
        n = max(h, w)
        out = np.zeros((n, n, 3), rgb.dtype)
        out[(n - h) // 2:(n - h) // 2 + h, (n - w) // 2:(n - w) // 2 + w] = rgb
        return out
    n = min(h, w)
    return rgb[(h - n) // 2:(h - n) // 2 + n, (w - n) // 2:(w - n) // 2 + n]


class OnnxClassifier:
    """Exported material classifier (optional).

    Reads training/export_material.py's metadata (``class_names``, ``input_names`` among
    visual / tactile / has_tactile, ``visual_size``, ``tactile_size``, ``visual_mean/std``,
    ``tactile_mean/std``); falls back to the simpler convention in the module docstring.
    """

    def __init__(self, path: str | Path, providers: list[str] | None = None) -> None:
        from reassembly.types import MATERIALS

        self.session = _session(path, providers)
        self.meta = m = read_metadata(self.session)
        self.classes = list(m.get("class_names") or m.get("classes") or MATERIALS)
        self.inputs = [i.name for i in self.session.get_inputs()]
        hw = tuple(int(v) for v in m.get("input_size_hw", (224, 224)))
        vs, ts = int(m.get("visual_size", hw[0])), int(m.get("tactile_size", hw[0]))
        self.visual = ((vs, vs), np.asarray(m.get("visual_mean", m.get("mean", IMAGENET_MEAN)), np.float32),
                       np.asarray(m.get("visual_std", m.get("std", IMAGENET_STD)), np.float32))
        self.tactile = ((ts, ts), np.asarray(m.get("tactile_mean", (0.5, 0.5, 0.5)), np.float32),
                        np.asarray(m.get("tactile_std", (0.5, 0.5, 0.5)), np.float32))
        self.legacy = "visual" not in self.inputs  # "image" (+ "tactile") convention

    def __call__(self, crop_rgb: np.ndarray, tactile_rgb: np.ndarray | None = None) -> tuple[str, np.ndarray]:
        feed: dict[str, np.ndarray] = {}
        for name in self.inputs:
            if name == "has_tactile":
                feed[name] = np.array([1.0 if tactile_rgb is not None else 0.0], np.float32)
            elif name == "tactile":
                hw, mean, std = self.tactile
                if tactile_rgb is None and ("has_tactile" not in self.inputs):
                    raise ValueError("models.classifier: this model needs a tactile frame")
                src = tactile_rgb if tactile_rgb is not None else np.zeros((*hw, 3), np.uint8)
                feed[name] = _prep(_square(src, pad=False), hw, mean, std)
            else:  # "visual" or the legacy "image"
                hw, mean, std = self.visual
                feed[name] = _prep(_square(crop_rgb, pad=True) if not self.legacy else crop_rgb, hw, mean, std)
        logits = self.session.run(None, feed)[0][0]
        p = np.exp(logits - logits.max())
        p /= p.sum()
        return self.classes[int(np.argmax(p))], p
