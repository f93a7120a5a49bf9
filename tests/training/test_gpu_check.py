"""benchmarks/gpu_check.py: the pack travels small and the run trains the paper recipe end to end (on CPU here)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import gpu_check  # noqa: E402

TINY = json.dumps({"fpn_dim": 32, "decoder_dims": [16, 8],
                   "backbone_kwargs": {"embed_dim": 24, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 2, 2]}})


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hardware.sim.scene_builder import write_toy_dataset

    root = tmp_path_factory.mktemp("gpu_scenes")
    for i in range(6):
        write_toy_dataset(root, np.random.default_rng(i), n_fragments=2, size=(160, 120), focal=200.0,
                          stem=f"{i:06d}")
    return root


def test_recipe_is_the_papers() -> None:
    rec = gpu_check.recipe("transfragnet", 224, {})
    assert rec["model"]["name"] == "transfragnet" and rec["model"]["img_size"] == 224
    assert rec["model"]["backbone"].startswith("swin_tiny")
    assert rec["loss"]["name"] == "tversky" and rec["loss"]["tversky"] == {"alpha": 0.7, "beta": 0.3}
    assert rec["optim"]["lr"] == 1e-4 and rec["batch_size"] == 16 and rec["augment"]["rotation_deg"] > 0


@pytest.mark.train
@pytest.mark.parametrize("amp", ["bf16", "none"])
def test_pack_then_run_on_cpu(scenes: Path, tmp_path: Path, amp: str) -> None:
    pack = tmp_path / "pack.npz"
    assert gpu_check.main(["pack", "--data", str(scenes), "--out", str(pack), "--n", "6", "--size", "64"]) == 0
    data = np.load(pack)
    assert data["images"].shape == (6, 64, 64, 3) and data["masks"].shape == (6, 64, 64) and data["masks"].any()
    out = tmp_path / "out"
    argv = ["run", "--pack", str(pack), "--out", str(out), "--device", "cpu", "--steps", "4", "--batch", "2",
            "--workers", "0", "--warmup", "1", "--held-out", "2", "--amp", amp, "--model-args", TINY]
    assert gpu_check.main(argv) == 0
    res = json.loads((out / "gpu_check.json").read_text())
    assert res["steps"] == 4 and res["settings"]["amp"] == amp and res["settings"]["channels_last"] is True
    assert res["settings"]["train_images"] == 4 and res["settings"]["held_out_images"] == 2
    assert res["train_images_per_s"] > 0 and res["inference_images_per_s"] > 0 and res["latency_ms_batch1"] > 0
    assert 0.0 <= res["held_out_iou"] <= 1.0 and np.isfinite(res["loss_first_20"])


def test_refusals(scenes: Path, tmp_path: Path) -> None:
    pack = tmp_path / "pack.npz"
    with pytest.raises(SystemExit, match="over --max-mib"):
        gpu_check.main(["pack", "--data", str(scenes), "--out", str(pack), "--n", "6", "--max-mib", "0.0001"])
    assert not pack.exists()
    with pytest.raises(SystemExit, match="no such file"):
        gpu_check.main(["run", "--pack", str(pack), "--out", str(tmp_path), "--device", "cpu"])
    gpu_check.main(["pack", "--data", str(scenes), "--out", str(pack), "--n", "3", "--size", "32"])
    with pytest.raises(SystemExit, match="need more than --held-out 32"):
        gpu_check.main(["run", "--pack", str(pack), "--out", str(tmp_path), "--device", "cpu"])
    import torch

    if not torch.cuda.is_available():  # CI and this machine: the default device is refused in one line
        with pytest.raises(SystemExit, match="torch sees no CUDA device"):
            gpu_check.main(["run", "--pack", str(pack), "--out", str(tmp_path)])
