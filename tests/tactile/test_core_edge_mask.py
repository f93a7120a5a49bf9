"""core.tactile.edge_mask is the contact boundary the simulator and the reconstruction share: it must stay
the binary erosion with the 4-neighbour cross and border value 0 it was written as before it moved to core."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from core.tactile import edge_mask
from reassembly.tactile.masks import edge_mask as reassembly_edge_mask

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def test_edge_mask_is_the_cross_erosion_boundary() -> None:
    rng = np.random.default_rng(0)
    for i in range(200):
        h, w = (int(n) for n in rng.integers(1, 40, 2))
        mask = rng.uniform(size=(h, w)) < rng.uniform(0.2, 0.95)
        if i % 3 == 0:
            mask = ndimage.binary_dilation(mask, iterations=2)
        want = mask & ~ndimage.binary_erosion(mask, structure=_CROSS, border_value=0)
        got = edge_mask(mask)
        assert got.dtype == bool and np.array_equal(got, want)
    assert reassembly_edge_mask is edge_mask


def test_edge_mask_frame_border_counts_as_outside() -> None:
    full = np.ones((4, 5), bool)
    ring = full.copy()
    ring[1:-1, 1:-1] = False
    assert np.array_equal(edge_mask(full), ring)
    with pytest.raises(ValueError, match="edge_mask"):
        edge_mask(np.ones(3, bool))
