"""Input fidelity (issue 13 item 5): a 16-bit frame keeps its 16 bits through the reader and the pipeline."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from datagen.tactile_sim import SimConfig, shapes, simulate_from_penetration
from reassembly.tactile import reconstruct
from reassembly.tactile.imageio import read_rgb
from reassembly.tactile.reconstruct_cli import main as reconstruct_main


def _press16(tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    """A shallow press written as 16-bit PNGs: its shading lives largely below the 8-bit step."""
    s = simulate_from_penetration(shapes.sphere_cap(4.0, 0.15), np.random.default_rng(21), SimConfig())
    bg = s.background.astype(np.float64) / 255.0
    frame = s.rgb.astype(np.float64) / 255.0
    # Smooth the 8-bit simulation into a true 16-bit signal (fine steps an 8-bit reader would lose).
    frame = cv2.GaussianBlur(frame, (0, 0), 1.0)
    f16 = np.round(frame * 65535).astype(np.uint16)
    b16 = np.round(cv2.GaussianBlur(bg, (0, 0), 1.0) * 65535).astype(np.uint16)
    cv2.imwrite(str(tmp / "f16.png"), f16[..., ::-1])
    cv2.imwrite(str(tmp / "b16.png"), b16[..., ::-1])
    return f16, b16


def test_16_bit_png_is_read_as_16_bit(tmp_path: Path) -> None:
    f16, _ = _press16(tmp_path)
    img = read_rgb(tmp_path / "f16.png")
    assert img.dtype == np.uint16
    assert np.array_equal(img, f16)


def test_16_bit_frame_reconstructs_at_full_precision(tmp_path: Path) -> None:
    f16, b16 = _press16(tmp_path)
    mask = np.zeros(f16.shape[:2], bool)
    mask[80:160, 110:210] = True
    exact = reconstruct(f16.astype(np.float64) / 65535, b16.astype(np.float64) / 65535, contact_mask=mask)
    read = reconstruct(read_rgb(tmp_path / "f16.png"), read_rgb(tmp_path / "b16.png"), contact_mask=mask)
    assert np.allclose(read.height_mm, exact.height_mm, atol=1e-9)


def test_cli_accepts_16_bit(tmp_path: Path, capsys) -> None:
    _press16(tmp_path)
    rc = reconstruct_main([str(tmp_path / "f16.png"), "--background", str(tmp_path / "b16.png"),
                           "--out", str(tmp_path / "out")])
    assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "f16_profile.png").is_file()
