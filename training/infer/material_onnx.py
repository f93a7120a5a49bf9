"""Material classification with an exported fusion model: numpy + OpenCV + onnxruntime only (no torch).

The input contract (crop with its margin, resize, normalisation, output decoding) is
``core.contracts.material``; its geometry helpers are re-exported here for the training data module,
so training and deployment cannot drift apart:

* visual: the square around the fragment's mask, enlarged by the contract's ``crop_margin``, resized to
  ``visual_size`` (:meth:`MaterialClassifier.classify_fragment` takes the full frame and the mask);
  :meth:`MaterialClassifier.classify` takes a crop already made and only pads it to a square;
* tactile: a GelSight RGB uint8 frame, centre-cropped to a square, resized to ``tactile_size``.

The fragment database's fallback calls :func:`classify_material` (or ``MaterialClassifier.classify``):
several tactile frames are averaged in probability space; with no frame the fused model runs its
missing-tactile path (``has_tactile = 0``), or a dedicated visual-only export when one is given, and the
result says ``used_tactile=False``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.contracts import ContractError, MaterialContract, decode_metadata
from core.contracts.material import (  # noqa: F401 - re-exported for training.datamodules.material
    TACTILE_MEAN,
    TACTILE_STD,
    center_square,
    crop_fragment,
    crop_square,
    normalize,
    resize_square,
    softmax,
    square_box,
)
from training.errors import TransFragInputError

MATERIAL_FORMAT = "transfrag-material/1"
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
    return softmax(logits)  # the contract's decoding (core.contracts.material)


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
        self.meta: dict[str, Any] = decode_metadata(self.session.get_modelmeta().custom_metadata_map)
        if self.meta.get("format") != MATERIAL_FORMAT:
            raise TransFragInputError(f"material model {path}: format {self.meta.get('format')!r} is not "
                                      f"{MATERIAL_FORMAT!r} (export it with training.export_material)")
        try:
            self.contract = MaterialContract.from_metadata(self.meta, f"material model {path}")
        except ContractError as e:
            raise TransFragInputError(str(e)) from None
        self.path = path
        self.variant: str = self.contract.variant
        self.class_names: tuple[str, ...] = self.contract.class_names
        self.inputs = {i.name for i in self.session.get_inputs()}

    def visual_input(self, rgb_crop: np.ndarray) -> np.ndarray:
        """A crop already made (no margin added here) -> (3, S, S) float32."""
        c = self.contract
        return normalize(resize_square(check_rgb(rgb_crop, "rgb_crop"), c.visual_size), c.visual_mean, c.visual_std)

    def fragment_input(self, frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Full frame + mask -> (3, S, S) float32, cropped with the contract's margin (as training did)."""
        try:
            return self.contract.visual_input(check_rgb(frame, "frame"), mask)
        except ContractError as e:
            raise TransFragInputError(str(e)) from None

    def tactile_input(self, frame: np.ndarray, k: int) -> np.ndarray:
        return self.contract.tactile_input(check_rgb(frame, f"tactile_frames[{k}]"), f"tactile_frames[{k}]")

    def probs(self, visual: np.ndarray | None, tactile: np.ndarray | None,
              has_tactile: np.ndarray | None) -> np.ndarray:
        """Batched (N, C) probabilities from already normalised inputs; only the graph's inputs are fed."""
        feeds = {"visual": visual, "tactile": tactile, "has_tactile": has_tactile}
        missing = [k for k in self.inputs if feeds.get(k) is None]
        if missing:
            raise TransFragInputError(f"material model {self.path.name} ({self.variant}) needs input(s) {missing}")
        logits = self.session.run([self.contract.output_name],
                                  {k: feeds[k].astype(np.float32) for k in self.inputs})[0]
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

    def classify_fragment(self, frame: np.ndarray, mask: np.ndarray,
                          tactile_frames: Sequence[np.ndarray] | None = None) -> MaterialPrediction:
        """Full camera frame + the fragment's mask: cropped by the contract (its margin), as in training."""
        return self._classify(None if frame is None else (lambda m: m.fragment_input(frame, mask)), tactile_frames)

    def classify(self, rgb_crop: np.ndarray | None, tactile_frames: Sequence[np.ndarray] | None = None
                 ) -> MaterialPrediction:
        """A crop already made (padded to a square, no margin added); see :meth:`classify_fragment`."""
        return self._classify(None if rgb_crop is None else (lambda m: m.visual_input(rgb_crop)), tactile_frames)

    def _classify(self, visual: Any, tactile_frames: Sequence[np.ndarray] | None) -> MaterialPrediction:
        frames = [] if tactile_frames is None else list(tactile_frames)
        variant = self.model.variant
        if variant == "tactile":
            if not frames:
                raise TransFragInputError("tactile_frames: the tactile-only material model needs at least one frame")
            t = np.stack([self.model.tactile_input(f, k) for k, f in enumerate(frames)])
            p = self.model.probs(None, t, None).mean(axis=0)
            return self._result(p, True, len(frames), "")
        if visual is None:
            raise TransFragInputError(f"rgb_crop: the {variant} material model needs the fragment's RGB crop")
        if variant == "visual":
            p = self.model.probs(visual(self.model)[None], None, None)[0]
            note = "visual-only model" + (f"; {len(frames)} tactile frame(s) ignored" if frames else "")
            return self._result(p, False, 0, note)
        if not frames:  # fused model without tactile: fall back to visual-only and say so
            if self.visual_model is not None:
                p = self.visual_model.probs(visual(self.visual_model)[None], None, None)[0]
                return self._result(p, False, 0, "no tactile frame: used the visual-only model")
            v = visual(self.model)[None]
            size = int(self.model.meta["tactile_size"])
            t = np.zeros((1, 3, size, size), np.float32)
            p = self.model.probs(v, t, np.zeros((1,), np.float32))[0]
            return self._result(p, False, 0, "no tactile frame: fused model on its visual-only path (has_tactile=0)")
        v = visual(self.model)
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
