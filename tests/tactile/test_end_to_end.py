"""Simulator -> reconstruction on analytic indenters, the thresholded mask, figure and CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.tactile_sim import SimConfig, shapes, simulate_from_penetration
from reassembly.tactile import TactileInputError, reconstruct, write_profile_figure
from reassembly.tactile.reconstruct_cli import main as reconstruct_main

CASES = {
    "sphere_cap": lambda: shapes.sphere_cap(4.0, 0.8),
    "cylinder_edge": lambda: shapes.cylinder_edge(3.0, 0.6, angle_rad=0.3),
    "wedge": lambda: shapes.wedge(120.0, 0.6, angle_rad=-0.4),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_height_rmse_with_ground_truth_mask(name: str) -> None:
    rng = np.random.default_rng(11)
    s = simulate_from_penetration(CASES[name](), rng, SimConfig(optics_variation=0.0))
    p = reconstruct(s.rgb, s.background, contact_mask=s.contact_mask)
    err = p.height_mm - s.height_mm
    m = s.contact_mask
    assert np.sqrt(np.mean(err[m] ** 2)) < 0.025
    assert np.abs(err).max() < 0.05
    assert abs(p.height_mm.max() - s.height_mm.max()) < 0.04


@pytest.mark.parametrize("name", sorted(CASES))
def test_randomised_sensor_with_default_calibration(name: str) -> None:
    # The shipped calibration is for the nominal sensor; a randomised unit stays usable.
    rng = np.random.default_rng(12)
    s = simulate_from_penetration(CASES[name](), rng, SimConfig(optics_variation=1.0))
    p = reconstruct(s.rgb, s.background, contact_mask=s.contact_mask)
    err = p.height_mm - s.height_mm
    assert np.sqrt(np.mean(err[s.contact_mask] ** 2)) < 0.08


def test_thresholded_mask_overlaps_truth() -> None:
    rng = np.random.default_rng(13)
    s = simulate_from_penetration(CASES["sphere_cap"](), rng)
    p = reconstruct(s.rgb, s.background)
    iou = (p.contact_mask & s.contact_mask).sum() / (p.contact_mask | s.contact_mask).sum()
    assert iou > 0.8
    assert p.edge_mask.any() and not (p.edge_mask & ~p.contact_mask).any()
    assert p.meta["mask_source"] == "threshold"


def test_markers_are_suppressed() -> None:
    rng = np.random.default_rng(14)
    s = simulate_from_penetration(CASES["sphere_cap"](), rng, SimConfig(optics_variation=0.0, markers=True))
    p = reconstruct(s.rgb, s.background, contact_mask=s.contact_mask, suppress_markers=True)
    err = p.height_mm - s.height_mm
    assert np.sqrt(np.mean(err[s.contact_mask] ** 2)) < 0.06


def test_figure_and_cli(tmp_path: Path) -> None:
    rng = np.random.default_rng(15)
    s = simulate_from_penetration(CASES["wedge"](), rng)
    p = reconstruct(s.rgb, s.background)
    fig = write_profile_figure(p, tmp_path / "fig.png")
    assert cv2.imread(str(fig)).shape == (240, 4 * 320, 3)
    cv2.imwrite(str(tmp_path / "f.png"), s.rgb[..., ::-1])
    cv2.imwrite(str(tmp_path / "bg.png"), s.background[..., ::-1])
    rc = reconstruct_main(
        [str(tmp_path / "f.png"), "--background", str(tmp_path / "bg.png"), "--out", str(tmp_path / "out")]
    )
    assert rc == 0
    data = np.load(tmp_path / "out" / "f_profile.npz")
    assert data["height_mm"].shape == (240, 320) and data["gradient"].shape == (240, 320, 2)
    assert (tmp_path / "out" / "f_profile.png").is_file()


def test_bad_inputs(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(16)
    s = simulate_from_penetration(CASES["sphere_cap"](), rng)
    with pytest.raises(TactileInputError, match="background: shape"):
        reconstruct(s.rgb, s.background[:, :100])
    with pytest.raises(TactileInputError, match="frame: expected an"):
        reconstruct(s.rgb[..., 0], s.background)
    with pytest.raises(TactileInputError, match="contact_mask: empty"):
        reconstruct(s.rgb, s.background, contact_mask=np.zeros((240, 320), bool))
    with pytest.raises(TactileInputError, match="contact_mask: empty"):
        reconstruct(s.background, s.background)
    with pytest.raises(TactileInputError, match="contact_mask: shape"):
        reconstruct(s.rgb, s.background, contact_mask=np.ones((10, 10), bool))
    (tmp_path / "junk.png").write_bytes(b"not a png")
    cv2.imwrite(str(tmp_path / "small.png"), s.background[:50, :50, ::-1])
    for args, needle in [
        (
            [str(tmp_path / "junk.png"), "--background", str(tmp_path / "junk.png")],
            "junk.png: not a readable image",
        ),
        ([str(tmp_path / "missing.png"), "--background", "x.png"], "missing.png: no such file"),
        ([str(tmp_path / "small.png"), "--background", str(tmp_path / "junk.png")], "junk.png"),
    ]:
        assert reconstruct_main([*args, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err
