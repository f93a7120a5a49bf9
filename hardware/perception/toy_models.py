"""Tiny ONNX models built with the onnx helper API: stand-ins for exported checkpoints in tests
and dry runs (no training, no torch).  They carry a full I/O contract (core.contracts) in their
metadata, as training/export.py and training/export_material.py write it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from core.contracts import MaterialContract, SegmenterContract, encode_metadata
from core.postprocess import PostprocessParams


def brightness_segmenter(path: str | Path, size_hw: tuple[int, int] = (240, 320), threshold: float = 0.4,
                         gain: float = 20.0, min_fragment_area: int = 200) -> Path:
    """logits = gain * (mean over RGB of x/255 - threshold): bright fragments on a dark table."""
    import onnx
    from onnx import TensorProto, helper

    h, w = size_hw
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["batch", 3, h, w])
    y = helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["batch", 1, h, w])
    nodes = [
        helper.make_node("ReduceMean", ["image"], ["m"], axes=[1], keepdims=1),
        helper.make_node("Sub", ["m", "t"], ["d"]),
        helper.make_node("Mul", ["d", "g"], ["logits"]),
    ]
    inits = [helper.make_tensor("t", TensorProto.FLOAT, [], [threshold]),
             helper.make_tensor("g", TensorProto.FLOAT, [], [gain])]
    graph = helper.make_graph(nodes, "brightness_segmenter", [x], [y], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8  # readable by onnxruntime >= 1.18
    contract = SegmenterContract((h, w), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0),
                                 PostprocessParams(threshold=0.5, smooth_sigma=0.0,
                                                   min_fragment_area=min_fragment_area))
    meta = {"format": "transfrag-segmentation/1", **contract.to_metadata(), "model": "toy brightness threshold"}
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v if isinstance(v, str) else json.dumps(v)
    onnx.checker.check_model(model)
    path = Path(path)
    onnx.save(model, str(path))
    return path


def constant_classifier(path: str | Path, label_index: int = 0, n_classes: int = 5, crop_margin: float = 0.1) -> Path:
    """A visual-only classifier whose logits always pick ``label_index`` (tests the plumbing, not a model)."""
    import onnx
    from onnx import TensorProto, helper

    from core.materials import MATERIALS

    x = helper.make_tensor_value_info("visual", TensorProto.FLOAT, ["batch", 3, 64, 64])
    y = helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["batch", n_classes])
    bias = np.full(n_classes, -5.0, np.float32)
    bias[label_index] = 5.0
    nodes = [helper.make_node("ReduceMean", ["visual"], ["m"], axes=[1, 2, 3], keepdims=0),
             helper.make_node("Unsqueeze", ["m", "ax"], ["m1"]),
             helper.make_node("Mul", ["m1", "zero"], ["z"]),
             helper.make_node("Add", ["z", "b"], ["logits"])]
    inits = [helper.make_tensor("ax", TensorProto.INT64, [1], [1]),
             helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0]),
             helper.make_tensor("b", TensorProto.FLOAT, [n_classes], bias.tolist())]
    model = helper.make_model(helper.make_graph(nodes, "constant_classifier", [x], [y], inits),
                              opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    names = (list(MATERIALS) + [f"class{k}" for k in range(len(MATERIALS), n_classes)])[:n_classes]
    contract = MaterialContract("visual", tuple(names), crop_margin, visual_size=64)
    for k, v in encode_metadata({"format": "transfrag-material/1", **contract.to_metadata()}).items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return Path(path)
