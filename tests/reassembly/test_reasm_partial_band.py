"""exp4 additions: the overhang band (widen_gap), the sweep's figures for any placement (gap_fit),
the full-resolution refinement, shared gaps filled in the best order, and the least-squares outline."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from reassembly.geometry import apply_transform, iou, make_transform, mask_to_contour, rasterize
from reassembly.partial import (
    GapConfig,
    fill_gaps,
    find_gaps,
    gap_fit,
    match_fragments_to_gaps,
    reassemble_partial,
    refine_alignment,
    refit_primitive,
    widen_gap,
)
from reassembly.synth import jagged_line


def _notched_plate(rng: np.random.Generator, band_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plate, body and piece where the piece's silhouette reaches ``band_px`` into the body (a slanted break)."""
    H, W = 220, 280
    plate = np.zeros((H, W), bool)
    plate[40:180, 20:260] = True
    down = jagged_line(rng, np.array([70.0, 40.0]), np.array([95.0, 100.0]), step_mm=5, amplitude_mm=2.5)
    up = jagged_line(rng, np.array([95.0, 100.0]), np.array([140.0, 40.0]), step_mm=5, amplitude_mm=2.5)
    notch = rasterize(np.vstack([down, up[1:], [[140, 30], [70, 30]]]), (H, W)) & plate
    body = plate & ~notch
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 1,) * 2)
    piece = cv2.dilate(notch.astype(np.uint8), k).astype(bool) & plate  # the overhang lies over the body
    return plate, body, piece


def test_widen_gap_recovers_the_overhang_band(rng: np.random.Generator) -> None:
    plate, body, piece = _notched_plate(rng, band_px=5)
    gap = find_gaps(body, expected_outline=plate)[0]
    before = iou(gap, piece)
    assert before < 0.85  # negative control: the body mask's gap misses the band
    wide = widen_gap(gap, body, float(piece.sum()))
    assert iou(wide, piece) > 0.95
    assert not (wide & ~plate).any()  # grown into the body only, never past the expected outline
    assert np.array_equal(widen_gap(gap, body, float(gap.sum()) - 1), gap)  # nothing to add: unchanged


def test_gap_fit_reproduces_the_sweep_figures(rng: np.random.Generator) -> None:
    plate, body, piece = _notched_plate(rng, band_px=0)
    gap = find_gaps(body, expected_outline=plate)[0]
    frag = rasterize(apply_transform(make_transform(np.radians(70.0), 200.0, 30.0), mask_to_contour(piece)), (300, 300))
    a = match_fragments_to_gaps([frag], [gap]).matches[0].alignment
    b = gap_fit(frag, gap, a.transform)
    assert np.isclose(a.iou, b.iou) and np.isclose(a.chamfer, b.chamfer) and np.isclose(a.score, b.score)


def test_refine_alignment_moves_a_perturbed_placement_back(rng: np.random.Generator) -> None:
    plate, body, piece = _notched_plate(rng, band_px=0)
    gap = find_gaps(body, expected_outline=plate)[0]
    c = mask_to_contour(piece).mean(axis=0)
    # A placement 2.5 deg and (3, -2) px off, about the piece's centre.
    off = make_transform(0.0, *(c + (3.0, -2.0))) @ make_transform(np.radians(2.5)) @ make_transform(0.0, *(-c))
    init = gap_fit(piece, gap, off)
    out = refine_alignment(piece, gap, init)
    assert out.score > init.score
    placed = cv2.warpAffine(piece.astype(np.uint8), out.transform[:2], piece.shape[::-1],
                            flags=cv2.INTER_NEAREST).astype(bool)
    assert iou(placed, piece) > 0.97 > iou(cv2.warpAffine(piece.astype(np.uint8), off[:2], piece.shape[::-1],
                                                          flags=cv2.INTER_NEAREST).astype(bool), piece)
    assert abs(np.degrees(np.arctan2(out.transform[1, 0], out.transform[0, 0]))) < 1.0


def test_refit_primitive_removes_the_noise_bias_of_the_hull() -> None:
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[:260, :260]
    disc = (xx - 130) ** 2 + (yy - 130) ** 2 <= 90**2
    bite = (xx - 200) ** 2 + (yy - 70) ** 2 <= 35**2
    m = (disc & ~bite).astype(np.uint8)
    sd = cv2.distanceTransform(m, cv2.DIST_L2, 5) - cv2.distanceTransform(1 - m, cv2.DIST_L2, 5)
    noise = cv2.GaussianBlur(rng.normal(size=m.shape).astype(np.float32), (0, 0), 12.0)
    body = (sd + noise * (1.5 / noise.std())) > 0
    hull = cv2.convexHull(mask_to_contour(body).astype(np.float32))
    first = np.zeros(body.shape, np.uint8)
    cv2.ellipse(first, cv2.fitEllipse(hull), 1, thickness=-1)
    refit = refit_primitive(body, "ellipse", cv2.fitEllipse(hull))
    missing = disc & bite
    # The hull's ellipse is too large all round: false gap along the whole rim (negative control).
    assert iou(first.astype(bool) & ~body, missing) < iou(refit & ~body, missing)
    assert abs(refit.sum() - disc.sum()) < abs(first.sum() - disc.sum())


def _two_piece_plate() -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """A plate with one gap left by two neighbouring pieces: a big square one and a small wedge."""
    H, W = 240, 300
    plate = np.zeros((H, W), bool)
    plate[40:200, 30:270] = True
    big = rasterize(np.array([[60.0, 40], [170, 40], [160, 130], [70, 120]]), (H, W)) & plate
    small = rasterize(np.array([[170.0, 40], [225, 40], [160, 130]]), (H, W)) & plate & ~big
    return plate, plate & ~big & ~small, [big, small]


@pytest.mark.slow  # ~5-10 s: three fills of two pieces and the joint re-fit
def test_shared_gap_filled_with_each_piece_in_its_place() -> None:
    plate, body, pieces = _two_piece_plate()
    frags = []
    for p, a in zip(pieces, (37.0, -81.0), strict=True):  # each piece turned and moved off on its own
        c = mask_to_contour(p)
        frags.append(rasterize(apply_transform(make_transform(np.radians(a)), c - c.mean(axis=0)) + 150.0, (300, 300)))
    res = reassemble_partial(body, frags, plate, widen=False)
    assert not res.unassigned and len(res.matches) == 2
    for m in res.matches:
        placed = cv2.warpAffine(frags[m.fragment].astype(np.uint8), m.alignment.transform[:2], (300, 240),
                                flags=cv2.INTER_NEAREST).astype(bool)
        assert iou(placed, pieces[m.fragment]) > 0.85
    gaps = find_gaps(body, GapConfig(), expected_outline=plate)
    assert len(gaps) == 1
    old, _ = fill_gaps(frags, gaps)  # negative control: the earlier pipeline, best pair first, no re-fit
    old_ious = [iou(cv2.warpAffine(frags[m.fragment].astype(np.uint8), m.alignment.transform[:2], (300, 240),
                                   flags=cv2.INTER_NEAREST).astype(bool), pieces[m.fragment]) for m in old]
    assert len(old) < 2 or min(old_ious) < 0.85


def test_bad_inputs_name_the_field() -> None:
    with pytest.raises(ValueError, match="gap_mask shape"):
        widen_gap(np.zeros((5, 5), bool), np.zeros((6, 6), bool), 10.0)
    with pytest.raises(ValueError, match="kind must be"):
        refit_primitive(np.ones((20, 20), bool), "hexagon", ((10, 10), (5, 5), 0))


def test_refit_rectangle_keeps_a_clean_rectangle() -> None:
    rect = np.zeros((200, 260), bool)
    rect[50:150, 40:220] = True
    body = rect.copy()
    body[50:90, 40:90] = False  # a corner gone
    out = refit_primitive(body, "rectangle", cv2.minAreaRect(cv2.convexHull(mask_to_contour(body).astype(np.float32))))
    assert iou(out, rect) > 0.98


def test_leftover_piece_placed_in_the_room_left_by_the_others() -> None:
    from reassembly.partial import GapMatch, _place_leftovers
    from reassembly.shape_align import AlignConfig

    plate, body, pieces = _two_piece_plate()
    gap = find_gaps(body, expected_outline=plate)[0]
    frags, truths = [], []
    for p, a in zip(pieces, (37.0, -81.0), strict=True):
        c = mask_to_contour(p).mean(axis=0)
        frags.append(rasterize(apply_transform(make_transform(np.radians(a)), mask_to_contour(p) - c) + 150.0,
                               (300, 300)))
        truths.append(make_transform(0.0, *c) @ make_transform(np.radians(-a)) @ make_transform(0.0, -150.0, -150.0))
    cfg = AlignConfig(chamfer_scale=3.0)
    placed = [GapMatch(0, 0, gap_fit(frags[0], gap, truths[0], cfg))]
    # Negative control: a strict minimum score leaves the small piece out.
    assert fill_gaps([frags[1]], [gap & ~pieces[0]], min_score=0.99, config=cfg)[1] == [0]
    out, left = _place_leftovers(frags, [gap], placed, [1], cfg)
    assert left == [] and len(out) == 2 and out[1].fragment == 1
    small = cv2.warpAffine(frags[1].astype(np.uint8), out[1].alignment.transform[:2], (300, 240),
                           flags=cv2.INTER_NEAREST).astype(bool)
    assert iou(small, pieces[1]) > 0.8
