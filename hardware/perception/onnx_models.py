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

from hardware.errors import ModelFileError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _session(path: str | Path, providers: list[str] | None, key: str = "models") -> Any:
    """An ONNX Runtime session, or a one-line ModelFileError naming the config key and the file."""
    import onnxruntime as ort

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{key}: {p} does not exist (export it with training/export.py)")
    try:
        return ort.InferenceSession(str(p), providers=providers or ["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own types (InvalidProtobuf, Fail, ...) for non-models
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ModelFileError(f"{key}: {p} is not a loadable ONNX model ({first[-160:]})") from None


def _floats(meta: dict[str, Any], name: str, default: Any, n: int, key: str, path: Any,
            positive: bool = False) -> np.ndarray:
    try:
        v = np.asarray(meta.get(name, default), dtype=np.float32).reshape(-1)
    except (TypeError, ValueError):
        v = np.array([np.nan], np.float32)
    if v.size != n or not np.isfinite(v).all() or (positive and not (v > 0).all()):
        raise ModelFileError(f"{key}: {path}: metadata '{name}' must be {n} finite"
                             f"{' positive' if positive else ''} numbers, got {meta.get(name)!r}")
    return v


def _size(meta: dict[str, Any], name: str, default: Any, key: str, path: Any) -> tuple[int, int]:
    v = meta.get(name, default)
    try:
        hw = tuple(int(x) for x in v)
        ok = len(hw) == 2 and all(x > 0 for x in hw) and all(float(x) == int(x) for x in v)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ModelFileError(f"{key}: {path}: metadata '{name}' must be [H, W] positive integers, got {v!r}")
    return hw  # type: ignore[return-value]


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

    def __init__(self, path: str | Path, providers: list[str] | None = None, key: str = "models.segmenter") -> None:
        self.path, self.key = Path(path), key
        self.session = _session(path, providers, key)
        self.meta = read_metadata(self.session)
        if "input_size_hw" not in self.meta:
            raise ModelFileError(f"{key}: {path} has no 'input_size_hw' metadata "
                                 "(not a training/export.py model)")
        self.hw = _size(self.meta, "input_size_hw", None, key, path)
        self.mean = _floats(self.meta, "mean", IMAGENET_MEAN, 3, key, path)
        self.std = _floats(self.meta, "std", IMAGENET_STD, 3, key, path, positive=True)
        self.input_name = self.meta.get("input_name", self.session.get_inputs()[0].name)
        if self.input_name not in [i.name for i in self.session.get_inputs()]:
            raise ModelFileError(f"{key}: {path}: metadata input_name {self.input_name!r} is not an input of the model")
        pp = dict(self.meta.get("postprocess") or {})
        if "threshold" in self.meta and self.meta["threshold"] is not None:
            pp["threshold"] = float(self.meta["threshold"])
        self.postprocess_params = pp
        # One run on a blank image now: a model with the wrong input or output shape fails here,
        # before the rig has moved, instead of in the middle of a run.
        try:
            out = self._logits(np.zeros((*self.hw, 3), np.uint8))
        except Exception as e:
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise ModelFileError(f"{key}: {path}: the model does not run on a {self.hw[0]}x{self.hw[1]} RGB "
                                 f"input ({first[-160:]})") from None
        if out.ndim != 4 or out.shape[:2] != (1, 1):
            raise ModelFileError(f"{key}: {path}: expected logits of shape (1, 1, H, W), got {tuple(out.shape)}")

    def _logits(self, rgb: np.ndarray) -> np.ndarray:
        return np.asarray(self.session.run(None, {self.input_name: _prep(rgb, self.hw, self.mean, self.std)})[0])

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        logits = self._logits(rgb)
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

    def __init__(self, path: str | Path, providers: list[str] | None = None, key: str = "models.classifier") -> None:
        from reassembly.types import MATERIALS

        self.session = _session(path, providers, key)
        self.meta = m = read_metadata(self.session)
        self.classes = list(m.get("class_names") or m.get("classes") or MATERIALS)
        self.inputs = [i.name for i in self.session.get_inputs()]
        hw = _size(m, "input_size_hw", (224, 224), key, path)
        vs, ts = (_size({"s": [m.get(k, hw[0])] * 2}, "s", None, key, path)[0] for k in ("visual_size", "tactile_size"))
        self.visual = ((vs, vs), _floats(m, "visual_mean", m.get("mean", IMAGENET_MEAN), 3, key, path),
                       _floats(m, "visual_std", m.get("std", IMAGENET_STD), 3, key, path, positive=True))
        self.tactile = ((ts, ts), _floats(m, "tactile_mean", (0.5, 0.5, 0.5), 3, key, path),
                        _floats(m, "tactile_std", (0.5, 0.5, 0.5), 3, key, path, positive=True))
        self.legacy = "visual" not in self.inputs  # "image" (+ "tactile") convention
        if not self.classes:
            raise ModelFileError(f"{key}: {path}: metadata names no classes")

    def __call__(self, frame_rgb: np.ndarray, mask: np.ndarray | None = None,
                 tactile_rgb: np.ndarray | None = None) -> tuple[str, np.ndarray]:
        if mask is not None:
            ys, xs = np.nonzero(mask)
            frame_rgb = frame_rgb[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
        crop_rgb = frame_rgb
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
