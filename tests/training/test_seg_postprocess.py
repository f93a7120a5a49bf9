from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from training.metrics import corner_errors, endpoint_error, mask_iou
from training.postprocess import PostprocessParams, extract_fragments, longest_chord, postprocess


def _rect(h: int = 80, w: int = 100, box: tuple[int, int, int, int] = (20, 10, 70, 40)) -> np.ndarray:
    m = np.zeros((h, w), bool)
    x0, y0, x1, y1 = box
    m[y0 : y1 + 1, x0 : x1 + 1] = True
    return m


def test_rectangle_points_are_opposite_corners() -> None:
    frags = extract_fragments(_rect(), PostprocessParams(min_fragment_area=10))
    assert len(frags) == 1
    pts = {tuple(p) for p in frags[0].points.astype(int).tolist()}
    assert pts in ({(20, 10), (70, 40)}, {(20, 40), (70, 10)})


def test_triangle_longest_chord_is_longest_side() -> None:
    m = np.zeros((100, 120), np.uint8)
    tri = np.array([[10, 80], [110, 80], [40, 20]], np.int32)  # longest side: (10,80)-(110,80)
    cv2.fillPoly(m, [tri], 1)
    (f,) = extract_fragments(m.astype(bool), PostprocessParams(min_fragment_area=10))
    assert endpoint_error(f.points, np.array([[10, 80], [110, 80]])) <= 1.0


def test_longest_chord_of_points() -> None:
    pts = np.array([[0, 0], [3, 4], [1, 1], [-3, -4]])
    assert sorted(map(tuple, longest_chord(pts).tolist())) == [(-3.0, -4.0), (3.0, 4.0)]


def test_area_filter_and_multiple_fragments() -> None:
    m = _rect(box=(5, 5, 30, 30)) | _rect(box=(50, 40, 90, 70)) | _rect(box=(70, 5, 72, 7))
    frags = extract_fragments(m, PostprocessParams(min_fragment_area=100))
    assert len(frags) == 2  # the 3x3 blob is filtered out
    assert frags[0].area > frags[1].area  # largest first
    assert len(extract_fragments(m, PostprocessParams(min_fragment_area=100, max_fragments=1))) == 1


def test_cleaning_removes_holes_and_specks_but_keeps_thin_boundaries() -> None:
    m = _rect(box=(20, 20, 80, 60))
    m[30:33, 30:33] = False  # small hole
    m[5:7, 5:7] = True  # speck
    m[40:42, 81:95] = True  # a thin 2-px spike attached to the fragment: a real jagged edge
    prob = m.astype(np.float32)
    params = PostprocessParams(smooth_sigma=0.0, min_hole_area=20, min_speck_area=10, min_fragment_area=50)
    final, frags = postprocess(prob, params)
    assert final[31, 31] and not final[6, 6]
    assert final[40:42, 81:95].all()  # an opening would have erased it
    assert len(frags) == 1


def test_postprocess_does_not_import_torch() -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np\n"
        "import training.postprocess as pp, training.metrics as mt\n"
        "m = np.zeros((20, 20)); m[5:15, 5:15] = 1\n"
        "print(len(pp.postprocess(m, pp.PostprocessParams(min_fragment_area=10))[1]), mt.mask_iou(m, m))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1", "1.0"]


def test_metrics_iou_and_matched_corner_error() -> None:
    a, b = _rect(box=(20, 10, 70, 40)), _rect(box=(22, 10, 72, 40))
    assert mask_iou(a, a) == 1.0 and mask_iou(np.zeros((4, 4)), np.zeros((4, 4))) == 1.0
    assert 0.8 < mask_iou(a, b) < 1.0
    other = _rect(box=(80, 60, 95, 75))
    cm = corner_errors([other, b], [a])  # b matches a; `other` is spurious
    assert cm.missed == 0 and cm.spurious == 1
    assert cm.errors[0] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="shapes differ"):
        mask_iou(a, a[:-1])
