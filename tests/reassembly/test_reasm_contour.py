"""Visual-tactile contour fusion on a synthetic fragment with a known, finely jagged edge."""
from __future__ import annotations

import cv2
import numpy as np

from reassembly.contour import SOURCE_TOUCH, SOURCE_VISION, FusionConfig, fuse_contour
from reassembly.geometry import make_transform, nn_distances, polygon_area, resample_polyline
from reassembly.synth import edge_profile, jagged_line, polygon_mask


def _fragment(rng: np.random.Generator) -> np.ndarray:
    # A 30 x 20 mm plate whose top edge is finely jagged (0.3 mm teeth every 0.6 mm).
    top = jagged_line(rng, np.array([30.0, 20.0]), np.array([0.0, 20.0]), step_mm=0.6, amplitude_mm=0.3)
    return np.vstack([[[0.0, 0.0], [30.0, 0.0]], top[:-1]]) + 5.0


def test_fusion_refines_edge_and_records_provenance(rng: np.random.Generator) -> None:
    true_poly = _fragment(rng)
    mm_per_px = 0.5
    mask, origin = polygon_mask(true_poly, mm_per_px)
    poly = true_poly - origin  # fragment frame = visual image in mm
    # Coarse vision: blur + threshold loses the teeth (what transparency does to a real mask).
    coarse = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 1.5) > 0.5
    truth = resample_polyline(poly, spacing=0.01)
    centres = [np.array([10.0, 25.0]) - origin, np.array([18.0, 25.0]) - origin]
    profiles = []
    for c in centres:
        p = edge_profile(rng, poly, c, 0.0)
        # The robot's pose is only approximate: 0.4 mm off across the edge, 2 degrees rotated.
        err = make_transform(np.radians(2.0), 0.2, 0.4)
        profiles.append(type(p)(**{**p.__dict__, "pose": err @ p.pose}))
    # A 2 degree pose error is beyond the default 1 degree bound: this case needs the free ICP.
    free = FusionConfig(pose_uncertainty_mm=None, pose_uncertainty_deg=None)
    fused = fuse_contour(coarse, mm_per_px, profiles, free)
    assert all(a.accepted for a in fused.alignments)
    touch = fused.source == SOURCE_TOUCH
    assert touch.sum() > 50 and (fused.source == SOURCE_VISION).sum() > 50
    d_touch = nn_distances(fused.points_mm[touch], truth)
    # Vision on the same arc: the coarse mask's outline where the sensors touched the jagged edge.
    vis = resample_polyline(np.vstack(cv2.findContours(coarse.astype(np.uint8), cv2.RETR_EXTERNAL,
                                                       cv2.CHAIN_APPROX_NONE)[0])[:, 0, :] * mm_per_px, spacing=0.1)
    lo, hi = fused.points_mm[touch].min(axis=0), fused.points_mm[touch].max(axis=0)
    on_arc = np.all((vis >= lo - 0.5) & (vis <= hi + 0.5), axis=1)
    d_vision = nn_distances(vis[on_arc], truth)
    assert np.median(d_touch) < 0.06  # touch is near-exact on the jagged edge...
    assert np.median(d_touch) < 0.5 * np.median(d_vision)  # ...and better than vision there
    # Tactile samples travel with the touch points only.
    assert np.isfinite(fused.height_mm[touch]).all() and np.isnan(fused.height_mm[~touch]).all()
    assert np.isfinite(fused.gradient[touch]).all()
    # Still one closed, simple outline of the right size.
    assert abs(polygon_area(fused.points_mm) / polygon_area(poly) - 1.0) < 0.03


def test_profile_with_bad_pose_is_rejected(rng: np.random.Generator) -> None:
    poly = _fragment(rng)
    mask, origin = polygon_mask(poly, 0.5)
    p = edge_profile(rng, poly - origin, np.array([10.0, 25.0]) - origin, 0.0)
    far = type(p)(**{**p.__dict__, "pose": make_transform(0.0, 0.0, -12.0) @ p.pose})
    nopose = type(p)(**{**p.__dict__, "pose": None})
    fused = fuse_contour(mask, 0.5, [far, nopose])
    assert not any(a.accepted for a in fused.alignments)
    assert (fused.source == SOURCE_VISION).all()
