"""The half-depth edge puts both sides of a slanted break on the same top-face line."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.tactile_sim import SimConfig, simulate_from_penetration
from reassembly.tactile import reconstruct
from reassembly.tactile.masks import edge_mask, level_edge_mask

DEPTH_MM, SLOPE = 0.8, 4.0


def _edge_column_mm(mask: np.ndarray, mm_per_px: float, border: int = 5) -> float:
    m = mask.copy()
    m[:border] = m[-border:] = False
    m[:, :border] = m[:, -border:] = False
    return float(np.nonzero(m)[1].mean() * mm_per_px)


def _sides(rng: np.random.Generator) -> tuple[dict, float]:
    cfg = SimConfig(optics_variation=0.0)
    s = cfg.sensor.mm_per_px
    x = np.arange(cfg.sensor.width_px) * s
    x0 = x[len(x) // 2]  # the top-face edge both fragments share
    # Undercut side: flat top up to x0, then the face falls away under the gel at SLOPE.
    under = np.clip(DEPTH_MM - SLOPE * np.clip(x - x0, 0, None), 0, None)
    # Overhang side: the top face starts at x0 and nothing lies beneath the gel beyond it.
    over = np.where(x >= x0, DEPTH_MM, 0.0)
    out = {}
    for name, row in (("under", under), ("over", over)):
        pen = np.tile(row, (cfg.sensor.height_px, 1))
        smp = simulate_from_penetration(pen, rng, cfg)
        out[name] = (reconstruct(smp.rgb, smp.background, contact_mask=smp.contact_mask), smp)
    return out, x0


def test_half_depth_edges_of_mates_coincide_where_contact_boundaries_do_not() -> None:
    sides, x0 = _sides(np.random.default_rng(3))
    level = {k: _edge_column_mm(p.edge_mask, p.mm_per_px) for k, (p, _) in sides.items()}
    contact = {k: _edge_column_mm(edge_mask(s.contact_mask), p.mm_per_px) for k, (p, s) in sides.items()}
    # Overhang: a smoothed step, whose half-depth level is the step itself; the contact boundary lies
    # outside it by the gel's spread.
    assert abs(level["over"] - x0) < 0.05 < abs(contact["over"] - x0)
    # Undercut: half the press depth down the face instead of all of it (plus the spread).
    assert abs(level["under"] - x0) == pytest.approx(0.5 * DEPTH_MM / SLOPE, abs=0.05)
    gap_level = abs(level["under"] - level["over"])
    gap_contact = abs(contact["under"] - contact["over"])
    assert gap_contact > 0.6
    assert gap_level < gap_contact / 3


def test_level_edge_rejects_bad_input() -> None:
    h = np.zeros((8, 8))
    with pytest.raises(ValueError, match="level"):
        level_edge_mask(h, h > -1, level=1.5)
    with pytest.raises(ValueError, match="shape"):
        level_edge_mask(h, np.ones((4, 4), bool))
    assert not level_edge_mask(h, np.zeros((8, 8), bool)).any()
