"""Simulated side presses on a broken pane: coverage of the plan, and mates' faces interlock at the true transform.

The relief-free control keeps part of the score (0.56 against 0.86 here): the face's shape across the
thickness is complementary on mates too; the fine relief is what lifts it (docs/reassembly.md).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reassembly.face_match import face_score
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
