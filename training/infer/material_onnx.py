"""Material classification with an exported fusion model: numpy + OpenCV + onnxruntime only (no torch).

This module also owns the input contract (crop, resize, normalisation) that the training data module
imports, so training and deployment cannot drift apart:

* visual: an RGB uint8 crop of one fragment, padded to a square (black), resized to ``visual_size``;
* tactile: a GelSight RGB uint8 frame, centre-cropped to a square, resized to ``tactile_size``.

The fragment database's fallback calls :func:`classify_material` (or ``MaterialClassifier.classify``):
several tactile frames are averaged in probability space; with no frame the fused model runs its
missing-tactile path (``has_tactile = 0``), or a dedicated visual-only export when one is given, and the
result says ``used_tactile=False``.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from training.errors import TransFragInputError

MATERIAL_FORMAT = "transfrag-material/1"
TACTILE_MEAN = (0.5, 0.5, 0.5)  # GelSight frames are not natural images: a neutral normalisation
TACTILE_STD = (0.5, 0.5, 0.5)
MIN_SIDE = 4  # smaller crops carry no usable texture and make cv2.resize degenerate


# --------------------------------------------------------------------------- preprocessing (shared with training)


def check_rgb(image: Any, name: str) -> np.ndarray:
    """An (H, W, 3) uint8 array, or a one-line TransFragInputError naming ``name``."""
    if not isinstance(image, np.ndarray):
        raise TransFragInputError(f"{name}: expected a numpy uint8 (H, W, 3) array, got {type(image).__name__}")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise TransFragInputError(f"{name}: expected uint8 (H, W, 3), got {image.dtype} {image.shape}")
    if min(image.shape[:2]) < MIN_SIDE:
        raise TransFragInputError(f"{name}: image {image.shape[:2]} is smaller than {MIN_SIDE}x{MIN_SIDE} px")
    return image


def square_box(bbox: Sequence[int], margin: float, min_side: int = 16) -> tuple[int, int, int]:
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


def crop_fragment(image: np.ndarray, mask: np.ndarray, size: int, margin: float = 0.1,
                  mask_background: bool = False) -> np.ndarray:
    """Crop one fragment around its (H, W) bool mask into a ``size`` x ``size`` uint8 RGB image."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise TransFragInputError("crop_fragment: the fragment mask is empty")
    bbox = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
    img = np.where(mask[..., None], image, 0).astype(np.uint8) if mask_background else image
    x0, y0, side = square_box(bbox, margin)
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


# --------------------------------------------------------------------------- ONNX inference


@dataclass
class MaterialPrediction:
    label: str
    probs: np.ndarray  # (num_classes,) in ``class_names`` order
    used_tactile: bool
    class_names: tuple[str, ...]
    n_tactile_frames: int = 0
    note: str = ""  # why tactile was not used, when it was not
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, float]:
        return {c: float(p) for c, p in zip(self.class_names, self.probs, strict=True)}


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


class OnnxMaterialModel:
    """One exported graph (``training.export_material``) with its metadata_props."""

    def __init__(self, onnx_path: str | Path, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        path = Path(onnx_path).expanduser()
        if not path.is_file():
            raise TransFragInputError(f"material model: no such file {path}")
        try:
            self.session = ort.InferenceSession(str(path), providers=providers or ["CPUExecutionProvider"])
        except Exception as e:  # noqa: BLE001 - onnxruntime raises its own pybind error types for bad files
            first = (str(e).strip().splitlines() or [type(e).__name__])[0][:160]
            raise TransFragInputError(f"material model {path}: not a loadable ONNX model ({first})") from None
        self.meta: dict[str, Any] = {}
        for k, v in self.session.get_modelmeta().custom_metadata_map.items():
            try:
                self.meta[k] = json.loads(v)
            except json.JSONDecodeError:
                self.meta[k] = v
        if self.meta.get("format") != MATERIAL_FORMAT:
            raise TransFragInputError(f"material model {path}: format {self.meta.get('format')!r} is not "
                                      f"{MATERIAL_FORMAT!r} (export it with training.export_material)")
        self.path = path
        self.variant: str = self.meta["variant"]
        self.class_names: tuple[str, ...] = tuple(self.meta["class_names"])
        self.inputs = {i.name for i in self.session.get_inputs()}

    def visual_input(self, rgb_crop: np.ndarray) -> np.ndarray:
        img = resize_square(check_rgb(rgb_crop, "rgb_crop"), int(self.meta["visual_size"]))
        return normalize(img, self.meta["visual_mean"], self.meta["visual_std"])

    def tactile_input(self, frame: np.ndarray, k: int) -> np.ndarray:
        img = center_square(check_rgb(frame, f"tactile_frames[{k}]"), int(self.meta["tactile_size"]))
        return normalize(img, self.meta["tactile_mean"], self.meta["tactile_std"])

    def probs(self, visual: np.ndarray | None, tactile: np.ndarray | None,
              has_tactile: np.ndarray | None) -> np.ndarray:
        """Batched (N, C) probabilities from already normalised inputs; only the graph's inputs are fed."""
        feeds = {"visual": visual, "tactile": tactile, "has_tactile": has_tactile}
        missing = [k for k in self.inputs if feeds.get(k) is None]
        if missing:
            raise TransFragInputError(f"material model {self.path.name} ({self.variant}) needs input(s) {missing}")
        logits = self.session.run(["logits"], {k: feeds[k].astype(np.float32) for k in self.inputs})[0]
        return _softmax(logits.astype(np.float64))


class MaterialClassifier:
    """The fragment database's material fallback: label + probabilities, visual-only when tactile is missing.

    ``onnx_path`` is a fused, visual or tactile export. ``visual_onnx`` (optional) is a dedicated
    visual-only export used instead of the fused model's missing-tactile path.
    """

    def __init__(self, onnx_path: str | Path, visual_onnx: str | Path | None = None,
                 providers: list[str] | None = None) -> None:
        self.model = OnnxMaterialModel(onnx_path, providers)
        self.visual_model = OnnxMaterialModel(visual_onnx, providers) if visual_onnx else None
        if self.visual_model is not None:
            if self.visual_model.variant != "visual":
                raise TransFragInputError(f"visual_onnx: {visual_onnx} is a {self.visual_model.variant!r} model, "
                                          "not 'visual'")
            if self.visual_model.class_names != self.model.class_names:
                raise TransFragInputError("visual_onnx: class names differ from the main model's")
        self.class_names = self.model.class_names

    def classify(self, rgb_crop: np.ndarray | None, tactile_frames: Sequence[np.ndarray] | None = None
                 ) -> MaterialPrediction:
        frames = [] if tactile_frames is None else list(tactile_frames)
        variant = self.model.variant
        if variant == "tactile":
            if not frames:
                raise TransFragInputError("tactile_frames: the tactile-only material model needs at least one frame")
            t = np.stack([self.model.tactile_input(f, k) for k, f in enumerate(frames)])
            p = self.model.probs(None, t, None).mean(axis=0)
            return self._result(p, True, len(frames), "")
        if rgb_crop is None:
            raise TransFragInputError(f"rgb_crop: the {variant} material model needs the fragment's RGB crop")
        if variant == "visual":
            p = self.model.probs(self.model.visual_input(rgb_crop)[None], None, None)[0]
            note = "visual-only model" + (f"; {len(frames)} tactile frame(s) ignored" if frames else "")
            return self._result(p, False, 0, note)
        if not frames:  # fused model without tactile: fall back to visual-only and say so
            if self.visual_model is not None:
                p = self.visual_model.probs(self.visual_model.visual_input(rgb_crop)[None], None, None)[0]
                return self._result(p, False, 0, "no tactile frame: used the visual-only model")
            v = self.model.visual_input(rgb_crop)[None]
            size = int(self.model.meta["tactile_size"])
            t = np.zeros((1, 3, size, size), np.float32)
            p = self.model.probs(v, t, np.zeros((1,), np.float32))[0]
            return self._result(p, False, 0, "no tactile frame: fused model on its visual-only path (has_tactile=0)")
        v = self.model.visual_input(rgb_crop)
        t = np.stack([self.model.tactile_input(f, k) for k, f in enumerate(frames)])
        vis = np.repeat(v[None], len(frames), axis=0)
        # Mean of per-frame probabilities: each press is an independent look at the same surface.
        p = self.model.probs(vis, t, np.ones((len(frames),), np.float32)).mean(axis=0)
        return self._result(p, True, len(frames), "")

    def _result(self, p: np.ndarray, used: bool, n: int, note: str) -> MaterialPrediction:
        return MaterialPrediction(self.class_names[int(np.argmax(p))], p.astype(np.float32), used,
                                  self.class_names, n, note)

    def __call__(self, rgb_crop: np.ndarray | None, tactile_frames: Sequence[np.ndarray] | None = None
                 ) -> tuple[str, np.ndarray, bool]:
        return classify_material(rgb_crop, tactile_frames, self)


def classify_material(rgb_crop: np.ndarray | None, tactile_frames: Sequence[np.ndarray] | None,
                      model: MaterialClassifier | str | Path) -> tuple[str, np.ndarray, bool]:
    """``(label, probs, used_tactile)``; ``model`` is a MaterialClassifier or the path of an export.

    For ``reassembly.retrieval.Retriever.identify(classify_material=...)`` wrap it in a closure, e.g.
    ``lambda: classify_material(crop, frames, clf)[0]``.
    """
    clf = model if isinstance(model, MaterialClassifier) else MaterialClassifier(model)
    pred = clf.classify(rgb_crop, tactile_frames)
    return pred.label, pred.probs, pred.used_tactile
