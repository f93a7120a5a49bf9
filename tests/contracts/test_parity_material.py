"""Material classifier parity and the crop mismatch of issue 14 (point 1).

Training's evaluation reads a fragment as MaterialPairDataset does (the square around the instance mask,
enlarged by ``crop_margin``); the rig hands runtime.classify the full frame and the detection's mask.
Both must feed the network the same tensors and get the same probabilities.  Before the contract the rig
cut the tight box and padded it, so with a 0.25 margin its visual input was a different picture.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.slow  # each exports a tiny model (a few seconds) after the torch import


def _training_item(tmp: Path, frame: np.ndarray, mask: np.ndarray, tactile: np.ndarray, ckpt: Path) -> dict:
    """One evaluation item exactly as training builds it, from files on disk."""
    from training.checkpoint_io import model_from_checkpoint
    from training.datamodules.material import MaterialPairDataset, MaterialSample, VisualRef

    _, hp = model_from_checkpoint(ckpt)
    dm = hp["data_meta"]
    cv2.imwrite(str(tmp / "rgb.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp / "inst.png"), (mask * 3).astype(np.uint16))
    cv2.imwrite(str(tmp / "gel.png"), cv2.cvtColor(tactile, cv2.COLOR_RGB2BGR))
    rec = MaterialSample("f0", "o0", "glass", [VisualRef(tmp / "rgb.png", tmp / "inst.png", 3)], [tmp / "gel.png"])
    aug = {"visual": {"mean": dm["visual_mean"], "std": dm["visual_std"]},
           "tactile": {"mean": dm["tactile_mean"], "std": dm["tactile_std"]}}
    ds = MaterialPairDataset([rec], "fused", train=False, visual_size=dm["visual_size"],
                             tactile_size=dm["tactile_size"], crop_margin=dm["crop_margin"],
                             mask_background=dm["mask_background"], augment=aug)
    return ds[0]


class _Recorder:
    """Wraps an ONNX Runtime session and keeps the feeds the rig sends it."""

    def __init__(self, session) -> None:  # noqa: ANN001
        self.session, self.feeds = session, []

    def run(self, names, feed):  # noqa: ANN001, ANN201
        self.feeds.append({k: np.array(v) for k, v in feed.items()})
        return self.session.run(names, feed)

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.session, name)


def _rig_classify(onnx_path: Path, frame: np.ndarray, mask: np.ndarray, tactile: np.ndarray):  # noqa: ANN202
    """The rig's path: hardware.runtime.classify with the loaded OnnxClassifier; returns (label, feed)."""
    from hardware.perception.onnx_models import OnnxClassifier
    from hardware.runtime import Detection, classify

    clf = OnnxClassifier(onnx_path)
    clf.session = _Recorder(clf.session)
    det = Detection("frag_00", mask, np.zeros((2, 2)), (0.0, 0.0), int(mask.sum()))
    label = classify(clf, frame, det, tactile)
    return label, clf.session.feeds[-1], clf


def test_rig_feeds_the_crop_training_made(material_export, frame, fragment_mask, tactile_pair, tmp_path) -> None:
    """Fails on the old rig (tight box, padded): its visual input differed from training's by a lot."""
    ckpt, onnx_path = material_export
    item = _training_item(tmp_path, frame, fragment_mask, tactile_pair[0], ckpt)
    _, feed, _ = _rig_classify(onnx_path, frame, fragment_mask, tactile_pair[0])
    assert np.abs(feed["visual"][0] - item["visual"].numpy()).max() < 1e-5
    assert np.abs(feed["tactile"][0] - item["tactile"].numpy()).max() < 1e-5
    assert float(feed["has_tactile"][0]) == float(item["has_tactile"]) == 1.0


def test_training_evaluation_and_rig_agree(material_export, frame, fragment_mask, tactile_pair, tmp_path,
                                           consts) -> None:
    from training.checkpoint_io import model_from_checkpoint

    ckpt, onnx_path = material_export
    item = _training_item(tmp_path, frame, fragment_mask, tactile_pair[0], ckpt)
    net, hp = model_from_checkpoint(ckpt)
    with torch.no_grad():
        logits = net(visual=item["visual"][None], tactile=item["tactile"][None],
                     has_tactile=item["has_tactile"][None])
    ref = torch.softmax(logits, 1)[0].numpy()
    label, _, clf = _rig_classify(onnx_path, frame, fragment_mask, tactile_pair[0])
    _, probs = clf(frame, fragment_mask, tactile_pair[0])
    assert np.abs(probs - ref).max() < 1e-5
    assert label == hp["class_names"][int(ref.argmax())]
    # every parameter came from the ONNX metadata
    c = clf.contract
    assert (c.crop_margin, c.visual_size, c.tactile_size) == (consts.crop_margin, 32, 24)
    assert c.visual_mean == consts.vis_mean and c.tactile_std == consts.tac_std


def test_old_tight_crop_differs(material_export, frame, fragment_mask) -> None:
    """The mismatch shown directly: the tight box (the old rig) is not the picture training saw."""
    from core.contracts.material import crop_fragment, resize_square

    ys, xs = np.nonzero(fragment_mask)
    tight = resize_square(frame[ys.min():ys.max() + 1, xs.min():xs.max() + 1], 32)
    trained = crop_fragment(frame, fragment_mask, 32, margin=0.25)
    assert np.abs(tight.astype(int) - trained.astype(int)).mean() > 10
