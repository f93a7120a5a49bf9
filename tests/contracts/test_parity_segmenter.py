"""Segmenter parity: one raw frame through training's evaluation (Predictor, PyTorch) and through the rig's
ONNX path (hardware.perception.onnx_models.OnnxSegmenter) gives the same probability, mask and fragments."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.slow  # each exports a tiny model (a few seconds) after the torch import


def test_training_evaluation_and_rig_agree(seg_export, frame, consts) -> None:
    from hardware.perception.onnx_models import OnnxSegmenter
    from training.evaluate import evaluate_set  # noqa: F401 - the evaluation entry point runs this Predictor
    from training.infer.onnx_runner import OnnxSegmenter as TrainingOnnx
    from training.infer.predictor import Predictor

    ckpt, onnx_path = seg_export
    train = Predictor.from_checkpoint(ckpt)
    rig = OnnxSegmenter(onnx_path)
    # The rig took every parameter from the file's metadata, and they are the checkpoint's.
    assert rig.contract == train.contract
    assert rig.contract.mean == consts.seg_mean and rig.contract.std == consts.seg_std and rig.hw == (32, 32)

    ref = train(frame)
    prob = rig.probability(frame)
    mask, frags = rig(frame)
    assert prob.shape == frame.shape[:2] == ref.prob.shape
    assert np.abs(prob - ref.prob).max() < 1e-4
    # A random net near the threshold could flip a pixel on float noise; the spread head keeps those few.
    sure = np.abs(ref.prob - train.contract.threshold) > 1e-3
    assert 0.05 < ref.mask.mean() < 0.95, "the fixture should give a non-trivial mask"
    assert (mask[sure] == ref.mask[sure]).all()
    assert len(frags) == len(ref.fragments)
    for a, b in zip(frags, ref.fragments, strict=True):
        assert a.area == b.area and np.allclose(a.points, b.points)
    # training's own ONNX runner (the evaluation of exports) agrees too
    assert np.abs(TrainingOnnx(onnx_path).probability(frame) - ref.prob).max() < 1e-4


def test_rig_reads_threshold_from_metadata(seg_export, frame, tmp_path) -> None:
    """A changed threshold in the file changes the rig's mask: the rig has no threshold of its own."""
    import onnx

    from core.contracts import encode_metadata
    from hardware.perception.onnx_models import OnnxSegmenter

    _, onnx_path = seg_export
    m = onnx.load(str(onnx_path))
    props = {p.key: p.value for p in m.metadata_props}
    pp = json.loads(props["postprocess"])
    pp["threshold"] = 0.9
    props.update(encode_metadata({"threshold": 0.9, "postprocess": pp}))
    del m.metadata_props[:]
    for k, v in props.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(m, str(tmp_path / "t.onnx"))
    low, high = OnnxSegmenter(onnx_path), OnnxSegmenter(tmp_path / "t.onnx")
    assert high.contract.threshold == 0.9
    assert high(frame)[0].sum() < low(frame)[0].sum()
