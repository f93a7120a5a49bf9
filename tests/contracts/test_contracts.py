"""The I/O contracts themselves (numpy + OpenCV + onnxruntime only, fast): metadata round trips, one-line
errors naming the key, the documented handling of older exports, and the rig reading every parameter
(the material crop margin above all) from the file."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.contracts import (
    CONTRACT_KEY,
    ContactContract,
    ContractError,
    MaterialContract,
    SegmenterContract,
    decode_metadata,
    encode_metadata,
)
from core.contracts.material import IMAGENET_MEAN, IMAGENET_STD, crop_fragment, normalize
from core.postprocess import PostprocessParams
from reassembly.types import MATERIALS

SEG = SegmenterContract((40, 56), (0.3, 0.4, 0.5), (0.2, 0.25, 0.3), PostprocessParams(threshold=0.6))
MAT = MaterialContract("fused", ("glass", "acrylic", "ceramic"), 0.2, visual_size=32, tactile_size=24)
CON = ContactContract((24, 32), True, (0.5,) * 3 + (0.0,) * 3, (0.25,) * 3 + (0.05,) * 3, 0.4, (48, 64))


@pytest.mark.parametrize("contract", [SEG, MAT, CON], ids=["segmenter", "material", "contact"])
def test_metadata_round_trip(contract) -> None:  # noqa: ANN001
    props = encode_metadata(contract.to_metadata())
    assert all(isinstance(v, str) for v in props.values())  # what ONNX metadata_props can hold
    assert type(contract).from_metadata(decode_metadata(props), "m.onnx") == contract


def test_core_needs_no_framework() -> None:
    code = ("import sys\n"
            "for m in ('torch', 'onnxruntime', 'lightning', 'bpy', 'training', 'hardware', 'datagen', 'reassembly'):\n"
            "    sys.modules[m] = None\n"
            "import core.contracts, core.postprocess\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[2])
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-800:]


@pytest.mark.parametrize(("cls", "meta", "needle"), [
    (SegmenterContract, {**SEG.to_metadata(), "mean": [0.1, 0.2]}, "metadata 'mean' must be 3 finite numbers"),
    (SegmenterContract, {**SEG.to_metadata(), "std": [1, 0, 1]}, "metadata 'std' must be 3 finite positive"),
    (SegmenterContract, {**SEG.to_metadata(), "input_size_hw": [32, 0]}, "metadata 'input_size_hw'"),
    (SegmenterContract, {**SEG.to_metadata(), "threshold": 0.5}, "'threshold' 0.5 differs from 'postprocess."),
    (SegmenterContract, {**SEG.to_metadata(), "resize": "cubic"}, "metadata 'resize' must be one of"),
    (SegmenterContract, MAT.to_metadata(), "io_contract='material/1', expected 'segmenter/1'"),
    (MaterialContract, {**MAT.to_metadata(), "crop_margin": -0.1}, "metadata 'crop_margin' must be a number"),
    (MaterialContract, {**MAT.to_metadata(), "input_names": ["visual"]}, "metadata 'input_names'"),
    (MaterialContract, {**MAT.to_metadata(), "class_names": ["a", "a"]}, "distinct names"),
    (MaterialContract, {**MAT.to_metadata(), CONTRACT_KEY: "material/2"}, "a newer export"),
    (ContactContract, {**CON.to_metadata(), "in_channels": 3}, "metadata 'in_channels' must be 6"),
    (ContactContract, {**CON.to_metadata(), "mean": [0.5] * 3}, "metadata 'mean' must be 6 finite"),
    (ContactContract, {**CON.to_metadata(), "threshold": 0}, "metadata 'threshold' must be a number in (0"),
])
def test_bad_metadata_is_one_line_naming_the_key(cls, meta, needle) -> None:  # noqa: ANN001
    with pytest.raises(ContractError) as e:
        cls.from_metadata(meta, "models.x: m.onnx")
    assert needle in str(e.value) and str(e.value).startswith("models.x: m.onnx: ") and "\n" not in str(e.value)


def test_older_segmenter_export_reads_with_documented_defaults() -> None:
    """What training/export.py wrote before the contract key: still runs exactly as the rig ran it."""
    old = {"format": "transfrag-segmentation/1", "input_name": "image", "input_size_hw": [40, 56],
           "mean": [0.3, 0.4, 0.5], "std": [0.2, 0.25, 0.3], "threshold": 0.6, "channel_order": "RGB",
           "postprocess": PostprocessParams(threshold=0.6).to_dict()}
    c = SegmenterContract.from_metadata(old, "old.onnx")
    assert c == SEG and (c.resize, c.output_resize) == ("area", "linear")
    with pytest.raises(ContractError, match="metadata has no 'postprocess'"):
        SegmenterContract.from_metadata({k: v for k, v in old.items() if k != "postprocess"}, "old.onnx")


def test_older_material_export_is_refused_with_a_fix() -> None:
    """No crop_margin: the margin it was trained with is unknown, so no default is guessed."""
    old = {k: v for k, v in MAT.to_metadata().items() if k not in (CONTRACT_KEY, "crop_margin", "min_crop_side")}
    with pytest.raises(ContractError, match=r"no 'crop_margin' .*re-export it with python -m "
                                            r"training.export_material") as e:
        MaterialContract.from_metadata(old, "models.classifier: old.onnx")
    assert "\n" not in str(e.value)
    assert MaterialContract.from_metadata({**old, "crop_margin": 0.2}, "x") == MAT


def test_material_crop_takes_the_margin() -> None:
    frame = np.zeros((60, 80, 3), np.uint8)
    frame[20:40, 30:50] = 200
    mask = frame[..., 0] > 0
    tight, wide = crop_fragment(frame, mask, 40, margin=0.0), crop_fragment(frame, mask, 40, margin=0.5)
    assert (tight > 0).all()  # the box fills the crop
    assert (wide[:9] == 0).all() and (wide[10:30, 10:30] == 200).all()  # a border of half the box each side
    with pytest.raises(ContractError, match="mask: the fragment mask is empty"):
        crop_fragment(frame, np.zeros((60, 80), bool), 40)
    with pytest.raises(ContractError, match=r"mask: shape \(6, 8\) does not match"):
        crop_fragment(frame, np.ones((6, 8), bool), 40)


def test_feeds_follow_the_variant() -> None:
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (60, 80, 3), dtype=np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[10:30, 20:60] = True
    gels = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(3)]
    f = MAT.feeds(frame, mask, gels)
    assert f["visual"].shape == (3, 3, 32, 32) and f["tactile"].shape == (3, 3, 24, 24)
    assert (f["has_tactile"] == 1).all()
    assert np.allclose(f["visual"][0], normalize(crop_fragment(frame, mask, 32, 0.2), MAT.visual_mean,
                                                 MAT.visual_std))
    none = MAT.feeds(frame, mask, [])
    assert none["has_tactile"].tolist() == [0.0] and not none["tactile"].any()
    tac = MaterialContract("tactile", MAT.class_names, 0.2)
    with pytest.raises(ContractError, match="needs at least one GelSight frame"):
        tac.feeds(None, None, [])
    label, p = MAT.decode(np.array([[0.0, 3.0, 0.0], [0.0, 1.0, 2.5]]))
    assert label == "acrylic" and p.shape == (3,) and abs(p.sum() - 1) < 1e-6


def _toy_classifier(tmp_path: Path, margin: float) -> Path:
    pytest.importorskip("onnx")
    from hardware.perception.toy_models import constant_classifier

    return constant_classifier(tmp_path / f"clf_{margin}.onnx", label_index=2, crop_margin=margin)


@pytest.mark.parametrize("margin", [0.0, 0.3])
def test_rig_classifier_crops_with_the_exported_margin(tmp_path, margin) -> None:  # noqa: ANN001
    """hardware.runtime.classify hands over frame + mask; the visual input is the contract's crop with the
    margin stored in the file (the old rig cut the tight box whatever the model was trained with)."""
    pytest.importorskip("onnxruntime")
    from hardware.perception.onnx_models import OnnxClassifier
    from hardware.runtime import Detection, classify

    clf = OnnxClassifier(_toy_classifier(tmp_path, margin))
    seen = []
    run = clf.session.run
    clf.session = type("S", (), {"run": lambda self, n, feed: (seen.append(feed), run(n, feed))[1]})()
    rng = np.random.default_rng(1)
    frame = rng.integers(0, 255, (60, 80, 3), dtype=np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[12:30, 25:55] = True
    det = Detection("frag_00", mask, np.zeros((2, 2)), (0.0, 0.0), int(mask.sum()))
    assert classify(clf, frame, det, None) == MATERIALS[2]
    # the toy export's contract: ImageNet normalisation at 64 px (written by toy_models.constant_classifier)
    want = normalize(crop_fragment(frame, mask, 64, margin), IMAGENET_MEAN, IMAGENET_STD)
    assert np.abs(seen[0]["visual"][0] - want).max() < 1e-6


def test_rig_refuses_an_export_without_the_margin(tmp_path) -> None:  # noqa: ANN001
    pytest.importorskip("onnxruntime")
    import onnx

    from hardware.errors import ModelFileError
    from hardware.perception.onnx_models import OnnxClassifier

    path = _toy_classifier(tmp_path, 0.1)
    m = onnx.load(str(path))
    keep = [(p.key, p.value) for p in m.metadata_props if p.key not in (CONTRACT_KEY, "crop_margin")]
    del m.metadata_props[:]
    for k, v in keep:
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(m, str(tmp_path / "old.onnx"))
    with pytest.raises(ModelFileError) as e:
        OnnxClassifier(tmp_path / "old.onnx")
    msg = str(e.value)
    assert msg.startswith(f"models.classifier: {tmp_path / 'old.onnx'}: metadata has no 'crop_margin'")
    assert "re-export" in msg and "\n" not in msg


def test_default_crop_margin_is_the_training_default() -> None:
    """A checkpoint without data_meta.crop_margin is exported with the margin training then cropped with."""
    import yaml

    from training.infer.contracts import DEFAULT_CROP_MARGIN

    conf = Path(__file__).parents[2] / "conf" / "data" / "material_pairs.yaml"
    assert yaml.safe_load(conf.read_text())["crop_margin"] == DEFAULT_CROP_MARGIN
    src = (Path(__file__).parents[2] / "training" / "datamodules" / "material.py").read_text()
    assert src.count(f"crop_margin: float = {DEFAULT_CROP_MARGIN}") == 2  # the dataset's and the data module's


def test_segmenter_contract_preprocess_and_decode() -> None:
    rgb = np.full((80, 112, 3), 128, np.uint8)
    x = SEG.preprocess(rgb)
    assert x.shape == (1, 3, 40, 56) and x.dtype == np.float32
    assert np.allclose(x[0, :, 0, 0], (128 / 255 - np.array(SEG.mean)) / np.array(SEG.std), atol=1e-6)
    p = SEG.probability_from_logits(np.zeros((1, 1, 40, 56), np.float32), (80, 112))
    assert p.shape == (80, 112) and np.allclose(p, 0.5)
    with pytest.raises(ContractError, match=r"expected logits of shape \(N, 1, H, W\)"):
        SEG.probability_from_logits(np.zeros((1, 2, 4, 4)), (8, 8))
    with pytest.raises(ContractError, match=r"image: expected uint8 \(H, W, 3\)"):
        SEG.preprocess(rgb.astype(np.float32))
    bgr = SegmenterContract((40, 56), SEG.mean, SEG.std, channel_order="BGR")
    img = np.zeros((40, 56, 3), np.uint8)
    img[..., 0] = 255
    assert bgr.preprocess(img)[0, 2].max() > bgr.preprocess(img)[0, 0].max()  # red moved to the last plane


def test_contact_contract_checks_the_frames() -> None:
    f = np.zeros((48, 64, 3), np.uint8)
    assert CON.preprocess(f, f).shape == (1, 6, 24, 32)
    with pytest.raises(ContractError, match="frame is 32x24, the model expects 64x48"):
        CON.preprocess(f[:24, :32], f[:24, :32])
    with pytest.raises(ContractError, match="background: shape"):
        ContactContract((24, 32), True, CON.mean, CON.std).preprocess(f, f[:, :32])
    assert json.loads(encode_metadata(CON.to_metadata())["frame_size_hw"]) == [48, 64]
