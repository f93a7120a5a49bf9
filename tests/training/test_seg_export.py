from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from training.checkpoint_io import load_checkpoint, model_from_checkpoint
from training.errors import UnsafeCheckpointError


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory: pytest.TempPathFactory, save_tiny_checkpoint) -> Path:
    """A Lightning-format checkpoint of an untrained tiny TransFragNet (export needs no training)."""
    return save_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.ckpt", seed=5)


class _Evil:
    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):  # noqa: ANN204 - unpickling this would create a file
        return (Path.touch, (self.target,))


def test_unsafe_checkpoint_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "pwned"
    bad = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "payload": _Evil(target)}, bad)
    assert not target.exists()
    with pytest.raises(UnsafeCheckpointError, match=r"refusing to load .*evil\.ckpt") as e:
        load_checkpoint(bad)
    assert "\n" not in str(e.value)
    assert not target.exists()  # nothing ran
    raw = tmp_path / "evil.pkl"
    raw.write_bytes(pickle.dumps(_Evil(target)))
    with pytest.raises(UnsafeCheckpointError):
        load_checkpoint(raw)
    assert not target.exists()


def test_checkpoint_roundtrip(tiny_ckpt: Path) -> None:
    net, hp = model_from_checkpoint(tiny_ckpt)
    assert hp["seed"] == 5 and not net.training
    with torch.no_grad():
        assert net(torch.zeros(1, 3, 32, 32)).shape == (1, 1, 32, 32)


@pytest.mark.slow
@pytest.mark.parametrize("impl", ["torchvision", "grid_sample"])
def test_export_parity_and_metadata(tiny_ckpt: Path, tmp_path: Path, impl: str) -> None:
    onnx = pytest.importorskip("onnx")
    from training.export import export

    meta = export(tiny_ckpt, tmp_path / "exp", deform_impl=impl)
    assert meta["parity"]["passed"], meta["parity"]
    assert meta["parity"]["batch"] == 2  # dynamic batch exercised
    side = json.loads((tmp_path / "exp" / "model.json").read_text())
    assert side["input_size_hw"] == [32, 32] and side["channel_order"] == "RGB" and len(side["mean"]) == 3
    assert len(side["source_checkpoint_sha256"]) == 64 and side["postprocess"]["min_fragment_area"] == 10
    m = onnx.load(str(tmp_path / "exp" / "model.onnx"))
    props = {p.key: p.value for p in m.metadata_props}
    assert props["source_checkpoint_sha256"] == side["source_checkpoint_sha256"]
    # The file carries the full I/O contract, equal to the one training's evaluation uses.
    from core.contracts import SegmenterContract, decode_metadata
    from training.infer.predictor import Predictor

    assert props["io_contract"] == "segmenter/1"
    assert SegmenterContract.from_metadata(decode_metadata(props), "m") == Predictor.from_checkpoint(tiny_ckpt).contract
    dim0 = m.graph.input[0].type.tensor_type.shape.dim[0]
    assert dim0.dim_param and not dim0.dim_value  # symbolic batch
    ops = {n.op_type for n in m.graph.node}
    assert ("DeformConv" in ops) == (impl == "torchvision")
    # The safetensors file rebuilds the same network.
    net, _ = model_from_checkpoint(tmp_path / "exp" / "model.safetensors")
    ref, _ = model_from_checkpoint(tiny_ckpt)
    x = torch.randn(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.allclose(net(x), ref(x), atol=1e-6)

    if impl == "torchvision":  # ONNX Runtime side without torch, as on the rig
        code = (
            "import sys; sys.modules['torch'] = None\n"
            "import numpy as np\n"
            "from training.infer.onnx_runner import OnnxSegmenter\n"
            f"s = OnnxSegmenter({str(tmp_path / 'exp' / 'model.onnx')!r})\n"
            "p = s.probability(np.zeros((40, 50, 3), np.uint8))\n"
            "print(p.shape, s.params.min_fragment_area)\n"
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr[-1500:]
        assert out.stdout.strip() == "(40, 50) 10"


@pytest.mark.slow
def test_predict_and_evaluate_cli(tiny_ckpt: Path, ours_root: Path, tmp_path: Path) -> None:
    from training import evaluate, predict

    out = tmp_path / "pred"
    assert predict.main(["--checkpoint", str(tiny_ckpt), "--input", str(ours_root / "images"), "--out", str(out),
                         "--tta", "--threshold", "1e-12"]) == 0
    doc = json.loads((out / "00000.json").read_text())
    assert doc["tta"] and doc["source"]["seed"] == 5 and len(doc["source"]["sha256"]) == 64
    frag = doc["fragments"][0]  # threshold ~0 -> the whole image is one fragment: corners of the image
    assert sorted(map(tuple, np.round(frag["points"]).astype(int).tolist())) in ([(0, 0), (63, 63)],
                                                                                 [(0, 63), (63, 0)])
    assert (out / "00000_overlay.png").is_file() and (out / "00000_mask.png").is_file()
    assert predict.main(["--checkpoint", str(tiny_ckpt), "--input", str(tmp_path / "no"), "--out", str(out)]) == 2

    rep = tmp_path / "rep"
    assert evaluate.main(["--model", f"tiny={tiny_ckpt}", "--test-set", f"synthetic={ours_root}",
                          "--test-set", f"again={ours_root}", "--out", str(rep)]) == 0
    report = json.loads((rep / "report.json").read_text())
    res = report["results"]["tiny"]["synthetic"]
    assert res["n_images"] == 8 and 0.0 <= res["mean_iou"] <= 1.0 and len(res["per_image"]) == 8
    assert "| tiny |" in (rep / "report.md").read_text()
