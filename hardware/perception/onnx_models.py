"""Run exported models with ONNX Runtime.  No torch: this is what the rig loads.

Every pre- and post-processing parameter is read from the model's ONNX ``metadata_props`` as its I/O
contract (core.contracts), the same classes training's evaluation and the exporters use; the rig has no
constants of its own for them.

* segmenter: core.contracts.segmenter (training/export.py writes it).  Exports made before the contract
  key existed still load: their keys are read, with the documented legacy defaults for the rest.
* classifier: core.contracts.material (training/export_material.py).  It receives the full camera frame
  and the fragment's mask, and the contract makes the crop with the margin training used.  An export
  without ``crop_margin`` is refused with a one-line error saying to re-export it: the margin it was
  trained with cannot be known, and guessing it is the mismatch of issue 14.

Bad files and bad metadata raise a one-line ModelFileError naming the config key and the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from core.contracts import ContractError, MaterialContract, SegmenterContract, decode_metadata
from hardware.errors import ModelFileError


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


def read_metadata(session: Any) -> dict[str, Any]:
    return decode_metadata(session.get_modelmeta().custom_metadata_map)


def _first_line(e: Exception) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0][-160:]


class OnnxSegmenter:
    """Exported segmenter: RGB frame -> probability map -> fragments with interaction points."""

    def __init__(self, path: str | Path, providers: list[str] | None = None, key: str = "models.segmenter") -> None:
        self.path, self.key = Path(path), key
        self.session = _session(path, providers, key)
        self.meta = read_metadata(self.session)
        try:
            self.contract = SegmenterContract.from_metadata(self.meta, f"{key}: {path}")
        except ContractError as e:
            raise ModelFileError(str(e)) from None
        self.hw = self.contract.input_size_hw
        self.input_name = self.contract.input_name
        names = [i.name for i in self.session.get_inputs()]
        if self.input_name not in names:
            raise ModelFileError(f"{key}: {path}: metadata input_name {self.input_name!r} is not an input of the model")
        self.postprocess_params = self.contract.postprocess.to_dict()
        # One run on a blank image now: a model with the wrong input or output shape fails here,
        # before the rig has moved, instead of in the middle of a run.
        try:
            out = self._logits(np.zeros((*self.hw, 3), np.uint8))
        except Exception as e:
            raise ModelFileError(f"{key}: {path}: the model does not run on a {self.hw[0]}x{self.hw[1]} RGB "
                                 f"input ({_first_line(e)})") from None
        if out.ndim != 4 or out.shape[:2] != (1, 1):
            raise ModelFileError(f"{key}: {path}: expected logits of shape (1, 1, H, W), got {tuple(out.shape)}")

    def _logits(self, rgb: np.ndarray) -> np.ndarray:
        c = self.contract
        outs = [o.name for o in self.session.get_outputs()]
        name = c.output_name if c.output_name in outs else outs[0]
        return np.asarray(self.session.run([name], {c.input_name: c.preprocess(rgb)})[0])

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        return self.contract.probability_from_logits(self._logits(rgb), rgb.shape[:2])

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Any]]:
        """(clean mask, fragments) with core.postprocess, as training's evaluation decodes."""
        return self.contract.decode(self.probability(rgb))


class OnnxClassifier:
    """Exported material classifier (optional): full frame + fragment mask (+ a GelSight frame) -> label."""

    def __init__(self, path: str | Path, providers: list[str] | None = None, key: str = "models.classifier") -> None:
        self.path, self.key = Path(path), key
        self.session = _session(path, providers, key)
        self.meta = read_metadata(self.session)
        try:
            self.contract = MaterialContract.from_metadata(self.meta, f"{key}: {path}")
        except ContractError as e:
            raise ModelFileError(str(e)) from None
        self.classes = list(self.contract.class_names)
        self.inputs = [i.name for i in self.session.get_inputs()]
        if sorted(self.inputs) != sorted(self.contract.input_names):
            raise ModelFileError(f"{key}: {path}: graph inputs {self.inputs} differ from the contract's "
                                 f"{list(self.contract.input_names)} (variant {self.contract.variant})")

    def __call__(self, frame_rgb: np.ndarray, mask: np.ndarray | None = None,
                 tactile_rgb: np.ndarray | None = None) -> tuple[str, np.ndarray]:
        """(label, probabilities).  ``mask`` None means the whole of ``frame_rgb`` is the fragment."""
        if mask is None:
            mask = np.ones(np.asarray(frame_rgb).shape[:2], bool)
        try:
            feed = self.contract.feeds(frame_rgb, mask, [] if tactile_rgb is None else [tactile_rgb])
        except ContractError as e:
            raise ValueError(f"{self.key}: {e}") from None
        logits = self.session.run([self.contract.output_name], feed)[0]
        return self.contract.decode(logits)
