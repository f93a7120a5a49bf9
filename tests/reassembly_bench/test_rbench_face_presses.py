"""Simulated side presses on a broken pane: coverage of the plan, and mates' faces interlock at the true transform.

The relief-free control keeps part of the score (0.56 against 0.86 here): the face's shape across the
thickness is complementary on mates too; the fine relief is what lifts it (docs/reassembly.md).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reassembly.face_agreement import face_score
from reassembly.geometry import make_transform
from simworld.face_presses import FacePressConfig, sample_face_presses
from simworld.scenes import break_object, gt_pair_transform, true_neighbours


@pytest.fixture(scope="module")
def pane():
    obj = break_object("pane_t", "pane", "glass", np.random.default_rng(11), "complete", 0.25, (2, 2),
                       ranges={"pane": {"width": (0.05, 0.05), "depth": (0.04, 0.04)}})
    a, b = true_neighbours(obj.fragments)[0]
    frags = {f.id: f for f in obj.fragments}
    return frags[a], frags[b]


@pytest.mark.slow
def test_mates_interlock_at_truth_not_when_slid_or_without_relief(pane) -> None:
    a, b = pane
    cfg = FacePressConfig()
    rep: dict = {}
    pa = sample_face_presses(a, np.random.default_rng(0), cfg, report=rep)
    pb = sample_face_presses(b, np.random.default_rng(1), cfg)
    assert rep["measured_coverage"] >= 0.8 and rep["planned_coverage"] >= 0.9
    T = gt_pair_transform(a, b)
    right = face_score(pa, pb, T)
    assert right.n_pairs >= 1 and right.score > 0.7
    # Slid 6 mm along the break (far beyond the pose-error search): the reliefs no longer meet.
    slid = make_transform(0.0, *(6.0 * pa[0].axis)) @ T
    assert face_score(pa, pb, slid).score < right.score - 0.3
    # Control: the generator's faces without the fine relief (same presses, same noise draws).
    smooth = replace(cfg, relief=False)
    qa = sample_face_presses(a, np.random.default_rng(0), smooth)
    qb = sample_face_presses(b, np.random.default_rng(1), smooth)
    assert face_score(qa, qb, T).score < right.score - 0.2


@pytest.mark.slow
def test_recess_places_mates_faces_on_one_surface(pane) -> None:
    """At the true transform B's face lies on A's (gap ~ 0); pushed 0.8 mm into A, the gap says 0.8 mm.

    Without the robot's pose error, so that what is checked is the recess itself (reconstructed frames).
    """
    a, b = pane
    cfg = FacePressConfig(pose_noise_mm=0.0, pose_noise_deg=0.0)
    pa = sample_face_presses(a, np.random.default_rng(0), cfg)
    pb = sample_face_presses(b, np.random.default_rng(1), cfg)
    T = gt_pair_transform(a, b)

    def gaps(T_ab: np.ndarray) -> dict[tuple[int, int], float]:
        return {(i, j): ag.gap_mm for i, j, ag in face_score(pa, pb, T_ab).agreements
                if ag.ncc > 0.5 and ag.gap_mm is not None}

    at_truth = gaps(T)
    assert len(at_truth) >= 3
    assert np.median(np.abs(list(at_truth.values()))) < 0.15
    i = max(range(len(pa)), key=lambda k: pa[k].area_mm2())
    pushed = gaps(make_transform(0.0, *(0.8 * pa[i].normal)) @ T)
    both = [k for k in at_truth if k in pushed and k[0] == i] or [k for k in at_truth if k in pushed]
    assert both
    shift = np.median([pushed[k] - at_truth[k] for k in both])
    assert abs(shift - 0.8) < 0.15


def test_presses_aim_at_the_plate_of_a_lid_piece_not_its_bounding_box() -> None:
    from simworld.face_presses import face_height_range

    obj = break_object("lid_t", "lid", "glass", np.random.default_rng(3), "complete", 0.25, (3, 3))
    t = obj.meta["params"]["thickness"]
    checked = 0
    for f in obj.fragments:
        lo_box, hi_box = (float(x) for x in f.mesh_table.bounds[:, 2])
        contour = f.contour_mm(0.5)
        broken = f.fracture_flags(contour)
        for p in contour[broken][::25]:
            lo, hi = face_height_range(f, p)
            assert lo_box - 1e-9 <= lo <= hi <= hi_box + 1e-9
            if hi_box - lo_box > 1.5 * t:  # a piece with skirt or knob: its box is taller than the plate
                # Negative control: the box middle is not the face's middle there.
                checked += abs(0.5 * (lo + hi) - 0.5 * (lo_box + hi_box)) > 0.25 * t
    assert checked >= 1


def _slanted_pane(offset_mm: float = 4.0):
    """Two pieces of a pane cut by one plane leaning ~30 deg off square (seeds on opposite faces)."""
    import datagen.geometry.fracture as fracture

    def two_seeds(solid, count, noise, rng, mid_wall=False):
        lo, hi = fracture._bounds(solid)
        c, t, d = 0.5 * (lo + hi), hi[2] - lo[2], offset_mm / 1000.0
        return np.array([c + [-d, 0.0, 0.5 * t], c + [d, 0.0, -0.5 * t]])

    real = fracture._draw_seeds
    fracture._draw_seeds = two_seeds
    try:
        obj = break_object("pane_s", "pane", "glass", np.random.default_rng(11), "complete", 0.25, (2, 2),
                           ranges={"pane": {"width": (0.05, 0.05), "depth": (0.04, 0.04)}})
    finally:
        fracture._draw_seeds = real
    return obj.fragments


@pytest.mark.slow
def test_tilted_retouch_images_a_slanted_face_the_vertical_gel_cannot() -> None:
    a, b = _slanted_pane()
    T = gt_pair_transform(a, b)
    scores = {}
    for passes in (0, 1):
        cfg = FacePressConfig(tilt_passes=passes)
        rep: dict = {}
        pa = sample_face_presses(a, np.random.default_rng(0), cfg, report=rep)
        pb = sample_face_presses(b, np.random.default_rng(1), cfg)
        scores[passes] = (face_score(pa, pb, T), pa, rep)
    vertical, tilted = scores[0], scores[1]
    # Negative control: upright presses meet the leaning face along a band too narrow to compare.
    assert vertical[0].n_pairs == 0 and vertical[2]["tilted_presses"] == 0
    # Tilted by the slant their first frame showed, the retouches give patches that face the mate's.
    assert tilted[2]["tilted_presses"] >= 2
    assert tilted[0].n_pairs >= 2 and tilted[0].score > 0.3
    tilts = [p.meta["tilt_deg"] for p in tilted[1] if p.meta.get("tilt_deg")]
    assert tilts and len({np.sign(t) for t in tilts}) == 1  # all lean the same way, into the face
    assert max(p.area_mm2() for p in tilted[1]) >= max(p.area_mm2() for p in vertical[1])
    assert tilted[2]["rig_seconds"] > vertical[2]["rig_seconds"]  # the retouches are paid for
