"""Contact U-Net parity: a GelSight frame and its background through training's evaluation input
(TactileDataset, PyTorch) and through the rig's ONNX path (OnnxContactSegmenter) give the same mask."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.slow  # exports a tiny model (a few seconds) after the torch import


def _write_folder(root: Path, frame: np.ndarray, bg: np.ndarray) -> None:
    for sub in ("frames", "masks"):
        (root / sub).mkdir(parents=True)
    cv2.imwrite(str(root / "frames" / "f0.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(root / "background.png"), cv2.cvtColor(bg, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(root / "masks" / "f0.png"), np.zeros(frame.shape[:2], np.uint8))


def test_training_evaluation_and_rig_agree(contact_export, tactile_pair, tmp_path) -> None:
    from reassembly.tactile.learned_mask import OnnxContactSegmenter
    from training.checkpoint_io import model_from_checkpoint
    from training.datamodules.tactile import TactileDataset, TactileItem
    from training.infer.contracts import contact_contract

    ckpt, onnx_path = contact_export
    frame, bg = tactile_pair
    net, hp = model_from_checkpoint(ckpt)
    train_c = contact_contract(hp, hp["threshold"], "ckpt")
    dm = hp["data_meta"]
    _write_folder(tmp_path / "set", frame, bg)
    item = TactileItem(tmp_path / "set", "f0.png", "frag", "glass", "folder")
    x = TactileDataset([item], dm["input_size_hw"], dm["use_difference"], dm["mean"], dm["std"],
                       dm["frame_size_hw"])[0]["image"]
    rig = OnnxContactSegmenter(onnx_path)
    assert rig.contract == train_c and rig.threshold == 0.4  # the checkpoint's, read from the metadata
    assert np.abs(rig.contract.preprocess(frame, bg)[0] - x.numpy()).max() < 1e-6
    with torch.no_grad():
        logits = net(x[None]).numpy()
    ref_prob = train_c.probability_from_logits(logits, frame.shape[:2])
    prob = rig.probability(frame, bg)
    assert np.abs(prob - ref_prob).max() < 1e-4
    ref_mask, mask = train_c.decode(ref_prob), rig.predict(frame, bg)
    sure = np.abs(ref_prob - 0.4) > 1e-3
    assert 0.05 < ref_mask.mean() < 0.95 and (mask[sure] == ref_mask[sure]).all()
