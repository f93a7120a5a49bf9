"""Material-dependent contact geometry: documented directions per material, and no change without one."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from datagen.tactile_sim import (
    MATERIAL_TACTILE,
    MINI,
    MaterialTactile,
    SimConfig,
    TactileSample,
    shapes,
    simulate_from_penetration,
)
from datagen.tactile_sim.material import round_edges
from reassembly.types import MATERIALS

SEEDS = range(6)


def _press(pen: np.ndarray, material: str | None, seed: int, **kw: object) -> TactileSample:
    return simulate_from_penetration(pen, np.random.default_rng(seed), SimConfig(material=material, **kw))


def _ripple_band_power(height: np.ndarray, lo_mm: float = 0.5, hi_mm: float = 2.0) -> float:
    """Spectral power of the height at 0.5-2 mm wavelengths in the frame centre, macro shape removed."""
    c = height[56:184, 96:224]
    yy, xx = np.mgrid[: c.shape[0], : c.shape[1]]
    basis = np.stack([np.ones(c.size), xx.ravel(), yy.ravel(), xx.ravel() ** 2, yy.ravel() ** 2, (xx * yy).ravel()], 1)
    res = (c.ravel() - basis @ np.linalg.lstsq(basis, c.ravel(), rcond=None)[0]).reshape(c.shape)
    res = res * np.hanning(c.shape[0])[:, None] * np.hanning(c.shape[1])[None]
    power = np.abs(np.fft.fft2(res)) ** 2
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(c.shape[1], MINI.mm_per_px), np.fft.fftfreq(c.shape[0], MINI.mm_per_px)))
    return float(power[(k > 1 / hi_mm) & (k < 1 / lo_mm)].sum() / power.size)


def test_every_class_has_an_entry() -> None:
    assert set(MATERIALS) == set(MATERIAL_TACTILE)


def test_default_is_bit_identical_to_the_geometry_only_simulator() -> None:
    pen = shapes.wedge(110, 0.7, angle_rad=0.3)
    a = _press(pen, None, 11, markers=True)
    rng = np.random.default_rng(11)
    b = simulate_from_penetration(pen, rng, SimConfig(markers=True))
    for x, y in ((a.rgb, b.rgb), (a.background, b.background), (a.height_mm, b.height_mm), (a.gradient, b.gradient)):
        assert np.array_equal(x, y)
    assert "material" not in a.meta
    # Digest of rgb + background recorded with the simulator before materials existed (commit f2f89b9);
    # it pins that material=None consumes the random stream exactly as before.
    digest = hashlib.sha256(a.rgb.tobytes() + a.background.tobytes()).hexdigest()
    assert digest == "77bb139fff7f3426c5e020ede9f07f31f69acd056e992dba6f12cda1c4242c0c"


def test_material_does_not_shift_the_sensor_draws() -> None:
    # The material uses a spawned stream, so gel sigma, LEDs and noise match the material-free frame.
    pen = shapes.sphere_cap(3.0, 0.8)
    plain, glass = _press(pen, None, 4), _press(pen, "glass", 4)
    assert plain.meta["gel_sigma_mm"] == glass.meta["gel_sigma_mm"]
    assert plain.meta["lambertian_params"] == glass.meta["lambertian_params"]
    assert not np.array_equal(plain.height_mm, glass.height_mm)
    assert glass.meta["material"] == "glass" and set(glass.meta["material_draw"]) >= {"stiffness", "edge_radius_mm"}
    again = _press(pen, "glass", 4)
    assert np.array_equal(again.rgb, glass.rgb)  # deterministic in the seed


@pytest.mark.parametrize("shape", ["sphere", "wedge"])
def test_plastic_imprint_is_shallower_softer_and_not_narrower_than_glass(shape: str) -> None:
    pen = shapes.sphere_cap(3.0, 0.8) if shape == "sphere" else shapes.wedge(120, 0.8)
    for seed in SEEDS:
        glass, plastic = _press(pen, "glass", seed), _press(pen, "plastic", seed)
        assert plastic.height_mm.max() < 0.9 * glass.height_mm.max()  # compliance: lower effective penetration
        g_glass = np.percentile(np.linalg.norm(glass.gradient, axis=-1)[glass.contact_mask], 95)
        g_plastic = np.percentile(np.linalg.norm(plastic.gradient, axis=-1)[plastic.contact_mask], 95)
        assert g_plastic < 0.9 * g_glass  # rounder, softer profile
        assert plastic.contact_mask.sum() >= glass.contact_mask.sum()  # load spread: at least as broad


def test_glass_ripple_spectrum_is_strongest() -> None:
    pen = shapes.cylinder_edge(60.0, 0.6)  # a nearly flat fracture face pressed over the whole centre
    power = {m: np.median([_ripple_band_power(_press(pen, m, s).height_mm) for s in SEEDS])
             for m in (None, "glass", "colorless_crystal", "acrylic", "plastic")}
    assert power["glass"] > 3 * max(power["acrylic"], power["plastic"], power["colorless_crystal"])
    assert min(power["acrylic"], power["plastic"], power["colorless_crystal"]) > 100 * power[None]


def test_edge_rounding_fillets_a_knife_edge() -> None:
    pen = shapes.wedge(90, 0.8)
    rounded = round_edges(pen, 0.4, MINI.mm_per_px)
    assert np.all(rounded <= pen + 1e-12)
    # A 90-degree apex filleted with radius r loses r (sqrt(2) - 1) of height.
    assert pen.max() - rounded.max() == pytest.approx(0.4 * (np.sqrt(2) - 1), abs=0.02)
    assert np.array_equal(round_edges(pen, 0.01, MINI.mm_per_px), pen)  # sub-pixel: unchanged


def test_unknown_material_and_custom_table() -> None:
    with pytest.raises(ValueError, match="material"):
        _press(shapes.sphere_cap(3.0, 0.5), "wood", 0)
    table = {"rubber": MaterialTactile(stiffness=(0.5, 0.5))}
    pen = shapes.sphere_cap(3.0, 0.5)
    s = simulate_from_penetration(pen, np.random.default_rng(0), SimConfig(material="rubber", material_table=table))
    assert s.penetration_mm.max() == pytest.approx(0.5 * pen.max())


# --------------------------------------------------------------------------- dataset pass-through


@pytest.fixture
def two_slabs(tmp_path: Path) -> Path:
    """One image with a glass and a plastic slab (labelled fracture faces), in the `make dataset` layout."""
    from tests.tactile_dataset.conftest import slab, write_ply

    root = tmp_path / "visual"
    frags = []
    for k, material in enumerate(("glass", "plastic")):
        fid = f"000000_o0_f{k:02d}"
        mesh, labels = slab((0.03, 0.02, 0.003))
        write_ply(root / "meshes" / f"{fid}.ply", mesh, labels)
        frags.append({"fragment_id": fid, "object_id": "000000_o0", "material": material, "mesh_file":
                      f"meshes/{fid}.ply", "to_parent": np.eye(4).tolist()})
    for sub, ext in (("images", "png"), ("masks", "png"), ("instances", "png"), ("depth", "npy")):
        (root / sub).mkdir(parents=True, exist_ok=True)
        (root / sub / f"000000.{ext}").write_bytes(b"x")
    (root / "meta").mkdir()
    (root / "meta" / "000000.json").write_text(json.dumps({"stem": "000000", "fragments": frags}))
    return root


def test_dataset_passes_the_material_label_through(two_slabs: Path, tmp_path: Path) -> None:
    from datagen.tactile_dataset import content_hash, run, validate_tactile_config
    from datagen.tactile_io import list_tactile_frames, read_tactile_frame
    from tests.tactile_dataset.conftest import make_cfg

    base = make_cfg(two_slabs, tmp_path / "plain", max_frames_per_fragment=2, finalize=False)
    with_mat = {**base, "output_dir": str(tmp_path / "mat"), "material_model": True}
    explicit_off = {**base, "material_model": False}
    assert content_hash(validate_tactile_config(explicit_off), None) == content_hash(
        validate_tactile_config(base), None)
    assert content_hash(validate_tactile_config(with_mat), None) != content_hash(validate_tactile_config(base), None)
    run(base)
    run(with_mat)
    ids = list_tactile_frames(tmp_path / "plain")
    assert ids == list_tactile_frames(tmp_path / "mat") and len(ids) == 4
    for fid in ids:
        _, _, _, h0, _, m0 = read_tactile_frame(tmp_path / "plain", fid)
        _, _, _, h1, _, m1 = read_tactile_frame(tmp_path / "mat", fid)
        assert "material_model" not in m0["sensor"]
        assert m1["sensor"]["material_model"] == m1["material"] == m0["material"]
        assert not np.array_equal(h0, h1)
        if m1["material"] == "plastic":
            assert h1.max() < h0.max()
