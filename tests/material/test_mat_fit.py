"""Behaviour: can each variant fit (memorise) a tiny labelled set?

A network that cannot drive its own training accuracy up on 20 distinct samples has an optimisation or input
problem, whatever its test accuracy says; this was the state of the tactile branch before the per-part lr
(``optim.lr_scale``), the plateau floor and ``model.tactile_norm=frame`` (docs/training.md). The frames are
simulated GelSight frames with a fresh sensor draw each (LED gain, tint, vignetting), like the real dataset;
labels cycle through the five classes, so the only way to fit them is to tell the frames apart.

Fixed step counts and seeds, no wall-clock assertions.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from datagen.tactile_sim import SensorSpec, SimConfig, simulate_from_penetration
from reassembly.types import MATERIALS
from tests.material.conftest import compose_material
from training.datamodules.material import MaterialPairDataset
from training.lit.material import MaterialModule

pytestmark = pytest.mark.train
N_FRAGMENTS = 20
SENSOR = SensorSpec(width_px=128, height_px=128, mm_per_px=0.12)


def _press(rng: np.random.Generator) -> np.ndarray:
    """A random edge-like imprint: a tilted ridge or a blunt corner, somewhere on the gel (mm)."""
    yy, xx = np.mgrid[: SENSOR.height_px, : SENSOR.width_px].astype(float)
    cx, cy = rng.uniform(30, 98, 2)
    theta = rng.uniform(0, np.pi)
    d = (xx - cx) * np.cos(theta) + (yy - cy) * np.sin(theta)
    along = -(xx - cx) * np.sin(theta) + (yy - cy) * np.cos(theta)
    width, depth = rng.uniform(4, 14), rng.uniform(0.4, 1.0)
    pen = np.clip(1.0 - np.abs(d) / width, 0, None) * depth
    if rng.random() < 0.5:
        pen *= along > rng.uniform(-20, 10)  # an end: a corner instead of a through-going edge
    return pen


def make_fit_set(root: Path, seed: int = 0) -> Path:
    """Real-rig folder layout: 20 fragments (4 per material), one distinct crop and one frame each."""
    rng = np.random.default_rng(seed)
    for k in range(N_FRAGMENTS):
        material = MATERIALS[k % len(MATERIALS)]
        fdir = root / material / f"frag{k:02d}"
        (fdir / "visual").mkdir(parents=True)
        (fdir / "tactile").mkdir()
        # Visual: smooth random blobs (no class colour: labels are arbitrary, only memorisation helps).
        crop = cv2.resize(rng.integers(0, 255, (6, 6, 3), dtype=np.uint8), (64, 64), interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(fdir / "visual" / "v0.png"), crop[..., ::-1])
        sample = simulate_from_penetration(_press(rng), np.random.default_rng([seed, k]), SimConfig(sensor=SENSOR))
        cv2.imwrite(str(fdir / "tactile" / "t0.png"), sample.rgb[..., ::-1])
    return root


@pytest.fixture(scope="module")
def fit_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fit_set(tmp_path_factory.mktemp("fit"))


def train_accuracy(root: Path, variant: str, overrides: list[str], epochs: int, tmp: Path, seed: int = 0,
                   augment: bool = False) -> float:
    """Train ``variant`` on all 20 fragments with the configured model and optimiser (dropout on; the configured
    augmentation only when ``augment``), then return its eval-mode accuracy on the same fragments."""
    torch.manual_seed(seed)
    cfg = compose_material([f"data.root={root}", f"model.variant={variant}", "data.num_workers=0", *overrides], tmp)
    dm = instantiate(cfg.data)
    dm.setup()
    records = [r for split in dm.splits.values() for r in split]
    assert len(records) == N_FRAGMENTS
    args = (variant, dm.visual_size, dm.tactile_size, dm.crop_margin, dm.mask_background, 0.0, dm.augment)
    train_ds, eval_ds = MaterialPairDataset(records, args[0], augment, *args[1:]), MaterialPairDataset(
        records, args[0], False, *args[1:])
    module = MaterialModule(OmegaConf.to_container(cfg.model), OmegaConf.to_container(cfg.optim), seed=seed)
    opt = module.configure_optimizers()
    opt = opt["optimizer"] if isinstance(opt, dict) else opt
    loader = torch.utils.data.DataLoader(train_ds, batch_size=10, shuffle=True,
                                         generator=torch.Generator().manual_seed(seed))
    module.train()
    for _ in range(epochs):
        for batch in loader:
            loss = module.criterion(module(batch["visual"], batch["tactile"], batch["has_tactile"]), batch["label"])
            opt.zero_grad()
            loss.backward()
            opt.step()
    module.eval()
    batch = next(iter(torch.utils.data.DataLoader(eval_ds, batch_size=len(eval_ds))))
    with torch.no_grad():
        pred = module(batch["visual"], batch["tactile"], batch["has_tactile"]).argmax(1)
    return float((pred == batch["label"]).float().mean())


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_tactile_branch_fits_twenty_frames(fit_root: Path, tmp_path: Path) -> None:
    acc = train_accuracy(fit_root, "tactile", ["experiment=material_scratch"], epochs=60, tmp=tmp_path)
    assert acc >= 0.9, f"tactile-only train accuracy {acc:.2f} on {N_FRAGMENTS} frames"


@pytest.mark.parametrize("variant", ["visual", "fused"])
def test_visual_and_fused_fit_twenty_fragments(fit_root: Path, tmp_path: Path, variant: str) -> None:
    acc = train_accuracy(fit_root, variant, ["experiment=material_scratch", "visual_size=48"], epochs=15,
                         tmp=tmp_path)
    assert acc >= 0.9, f"{variant} train accuracy {acc:.2f} on {N_FRAGMENTS} fragments"


def test_scratch_experiment_keeps_the_paper_network(tmp_path: Path) -> None:
    paper = compose_material(["experiment=material_paper"], tmp_path)
    scratch = compose_material(["experiment=material_scratch"], tmp_path)
    assert paper.model.tactile_norm == "none" and dict(paper.optim.lr_scale) == {"visual": 1.0, "tactile": 1.0,
                                                                                  "head": 1.0}
    assert paper.optim.lr == scratch.optim.lr == 1e-4
    assert scratch.model.tactile_norm == "frame" and scratch.optim.lr_scale.tactile == 10.0
    for key in ("tactile_channels", "tactile_dim", "visual_dim", "hidden", "dropout", "backbone"):
        assert paper.model[key] == scratch.model[key]


def test_lr_groups_and_plateau_floor(tmp_path: Path) -> None:
    cfg = compose_material(["experiment=material_scratch", "model.variant=fused"], tmp_path)
    module = MaterialModule(OmegaConf.to_container(cfg.model), OmegaConf.to_container(cfg.optim))
    sched = module.configure_optimizers()
    opt, rop = sched["optimizer"], sched["lr_scheduler"]["scheduler"]
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    assert lrs == pytest.approx({"visual": 1e-3, "tactile": 1e-3, "head": 1e-3})
    assert rop.min_lrs == pytest.approx([lr / 16 for lr in lrs.values()])
    for _ in range(200):  # a val loss that never improves
        rop.step(1.0)
    assert [g["lr"] for g in opt.param_groups] == pytest.approx(rop.min_lrs)
    with pytest.raises(ValueError, match="lr_scale"):
        bad = {**OmegaConf.to_container(cfg.optim), "lr_scale": {"backbone": 2.0}}
        MaterialModule(OmegaConf.to_container(cfg.model), bad).configure_optimizers()


def test_frame_standardisation_is_per_frame_and_keeps_the_placeholder_zero() -> None:
    from training.models.material_fusion import FrameStandardize

    x = torch.rand(3, 3, 16, 16)
    x[2] = 0.0  # the fused model's missing-tactile placeholder
    y = FrameStandardize()(x * 3.0 + 1.0)  # a sensor draw's gain and offset
    assert torch.allclose(y[:2], FrameStandardize()(x[:2]), atol=1e-2)
    assert torch.allclose(y[:2].mean((2, 3)), torch.zeros(2, 3), atol=1e-5)
    assert torch.count_nonzero(y[2]) == 0


def test_frame_standardisation_exports_with_parity(tmp_path: Path) -> None:
    """The option lives in the graph, so the ONNX file and training.infer.material_onnx need nothing new."""
    from training.export_material import export_material

    torch.manual_seed(0)
    mod = MaterialModule({"name": "material_fusion", "variant": "fused", "tactile_norm": "frame"}, {"name": "adam"},
                         data_meta={"visual_size": 32, "tactile_size": 32}, seed=3)
    ckpt = tmp_path / "fused.ckpt"
    torch.save({"state_dict": mod.state_dict(), "hyper_parameters": dict(mod.hparams)}, ckpt)
    meta = export_material(ckpt, tmp_path / "export", exporter="legacy")
    assert meta["parity"]["passed"]
