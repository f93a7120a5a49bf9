"""Partial-fracture gap matching: gap from the body mask, fragment aligned into it."""
from __future__ import annotations

import numpy as np

from reassembly.geometry import apply_transform, make_transform, mask_to_contour, nn_distances, rasterize
from reassembly.partial import GapConfig, find_gaps, load_segmenter, match_fragments_to_gaps
from reassembly.shape_align import AlignConfig
from reassembly.synth import jagged_line


def _plate_with_notch(rng: np.random.Generator, x0: float) -> tuple[np.ndarray, np.ndarray]:
    """A 200 x 120 px plate with an asymmetric jagged notch cut from its top edge at x0."""
    H, W = 200, 260
    plate = np.zeros((H, W), bool)
    plate[40:160, 20:240] = True
    down = jagged_line(rng, np.array([x0, 40.0]), np.array([x0 + 20, 85.0]), step_mm=5, amplitude_mm=2.5)
    up = jagged_line(rng, np.array([x0 + 20, 85.0]), np.array([x0 + 45, 40.0]), step_mm=5, amplitude_mm=2.5)
    notch = rasterize(np.vstack([down, up[1:], [[x0 + 45, 30], [x0, 30]]]), (H, W))
    return plate & ~notch, plate & notch


def test_gap_found_from_body_mask_and_fragment_aligned(rng: np.random.Generator) -> None:
    body, piece = _plate_with_notch(rng, 60.0)
    gaps = find_gaps(body)  # default: convex hull minus body
    assert len(gaps) == 1
    assert abs(gaps[0].sum() / piece.sum() - 1.0) < 0.05
    # The detached fragment lies elsewhere, rotated by 110 degrees.
    T_true = make_transform(np.radians(110.0), 150.0, 140.0)
    frag_pts = apply_transform(T_true, mask_to_contour(piece))
    frag_mask = rasterize(frag_pts, (300, 300))
    res = match_fragments_to_gaps([frag_mask], gaps, AlignConfig(chamfer_scale=3.0, allow_mirror=False))
    m = res.matches[0].alignment
    assert m.iou > 0.85 and m.chamfer < 2.0  # pixels, cf. the paper's 2.4-5.2 px
    err = (m.angle_deg + 110.0 + 180) % 360 - 180
    assert abs(err) < 2.0
    placed = apply_transform(m.transform, mask_to_contour(frag_mask))
    assert np.median(nn_distances(placed, mask_to_contour(piece))) < 1.5


def test_two_gaps_two_fragments_assigned(rng: np.random.Generator) -> None:
    body1, piece1 = _plate_with_notch(rng, 40.0)
    body2, piece2 = _plate_with_notch(rng, 150.0)
    body = body1 & body2
    gaps = find_gaps(body)
    assert len(gaps) == 2
    frags = []
    for a, p in ((0.8, piece2), (-2.0, piece1)):
        c = mask_to_contour(p)
        c = apply_transform(make_transform(a), c - c.mean(axis=0)) + 130.0  # rotate about its centre
        frags.append(rasterize(c, (260, 260)))
    res = match_fragments_to_gaps(frags, gaps)
    assert len(res.matches) == 2 and not res.unassigned
    for m in res.matches:  # each fragment lands in the gap of the piece it came from
        piece = piece2 if m.fragment == 0 else piece1
        assert (gaps[m.gap] & piece).sum() > 0.8 * piece.sum()


def test_other_gap_finders_and_sam_hook(rng: np.random.Generator) -> None:
    yy, xx = np.mgrid[:200, :200]
    disc = (xx - 100) ** 2 + (yy - 100) ** 2 <= 80**2
    bite = (xx - 160) ** 2 + (yy - 60) ** 2 <= 30**2
    body = disc & ~bite
    missing = disc & bite
    ell = find_gaps(body, GapConfig(method="ellipse"))
    assert abs(ell[0].sum() / missing.sum() - 1.0) < 0.1  # the hull would lose the rim segment
    hull = find_gaps(body)
    assert hull[0].sum() < ell[0].sum()
    assert find_gaps(body, expected_outline=disc)[0].sum() > 0.95 * missing.sum()
    seen = {}

    def factory(checkpoint: str):
        seen["ckpt"] = checkpoint
        return lambda image, body_mask: missing  # a stand-in for a SAM-backed segmenter

    seg = load_segmenter(factory, "/models/sam_vit_h.pth")
    gaps = find_gaps(body, segmenter=seg, image=np.zeros((200, 200, 3), np.uint8))
    assert seen["ckpt"] == "/models/sam_vit_h.pth" and np.array_equal(gaps[0], missing)
