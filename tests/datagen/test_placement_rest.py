"""Resting poses: a flat shard lies on a face, not on its narrow cut edge (``datagen.placement``)."""
from __future__ import annotations

import numpy as np
import trimesh

from datagen.placement import resting_poses


def _up_axis_of_thickness(pose: np.ndarray) -> float:
    """|z component| of the slab's thin axis (its local z) after the resting pose: 1 lying flat."""
    return float(abs((pose[:3, :3] @ np.array([0.0, 0.0, 1.0]))[2]))


def test_a_flat_shard_does_not_rest_on_its_edge() -> None:
    slab = trimesh.creation.box(extents=(0.06, 0.04, 0.005))  # a 5 mm pane piece with square cuts
    poses, probs = resting_poses(slab)
    assert len(poses) == 2 and np.isclose(probs.sum(), 1.0)  # face up and face down
    assert all(_up_axis_of_thickness(p) > 0.999 for p in poses)
    # Negative control: without the tipping margin the four edges are "stable" too (the edges tip over
    # at atan(2.5 / 20) = 7 deg and atan(2.5 / 30) = 5 deg) and take part of the landings.
    loose, loose_probs = resting_poses(slab, min_tipping_deg=0.0)
    edge = [p for p, _ in zip(loose, loose_probs, strict=True) if _up_axis_of_thickness(p) < 0.5]
    assert len(edge) == 4
    assert sum(w for p, w in zip(loose, loose_probs, strict=True) if _up_axis_of_thickness(p) < 0.5) > 0.05


def test_a_cube_keeps_all_six_faces() -> None:
    poses, probs = resting_poses(trimesh.creation.box(extents=(0.03, 0.03, 0.03)))
    assert len(poses) == 6 and np.allclose(probs, 1 / 6, atol=1e-6)  # tipping at 45 deg on every face
