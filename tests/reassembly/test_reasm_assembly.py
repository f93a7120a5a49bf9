"""Assembly planning: a disc cut into 4-5 pieces is put back together."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from reassembly.assembly import AssemblyConfig, assembly_errors, compute_pair_matches, plan_assembly
from reassembly.assembly_render import render_assembly
from reassembly.contour import FusedContour
from reassembly.geometry import make_transform
from reassembly.matching.pairwise import PairMatch, ScoreBreakdown
from reassembly.synth import cut_disc, random_polygon


@pytest.mark.parametrize(("n_pieces", "seed"), [(4, 11), (5, 12)])
def test_disc_reassembly_recovers_all_transforms(tmp_path: Path, n_pieces: int, seed: int) -> None:
    scene = cut_disc(np.random.default_rng(seed), n_pieces=n_pieces)
    plan = plan_assembly(scene.fragments)
    assert plan.unplaced == {}
    assert len(plan.assemblies) == 1
    asm = plan.assemblies[0]
    assert sorted(p.id for p in asm.placements) == sorted(scene.fragments)
    assert [p.order for p in asm.placements] == list(range(n_pieces))
    # every fragment after the anchor is attached to one placed before it
    seen = {asm.anchor}
    for p in asm.placements[1:]:
        assert p.attached_to in seen
        seen.add(p.id)
    for fid, (rot, trans) in assembly_errors(asm, scene.poses, scene.fragments).items():
        assert rot < 2.0 and trans < 1.0, (fid, rot, trans)
    # Tree edges join true neighbours; a loop closure flagged inconsistent is a false pair that the
    # check caught (opposite pieces touching only at the centre), never a true neighbour.
    def neighbours(a: str, b: str) -> bool:
        d = cKDTree(scene.world_contours[a]).query(scene.world_contours[b], k=1)[0]
        return int(np.sum(d < 0.3)) > 20

    assert all(neighbours(p.id, p.attached_to) for p in asm.placements[1:])
    for lc in asm.loops:
        assert lc.consistent == neighbours(lc.a, lc.b), lc
    out = tmp_path / "plan.json"
    plan.write_json(out)
    data = json.loads(out.read_text())
    assert {p["id"] for p in data["assemblies"][0]["placements"]} == set(scene.fragments)
    img = render_assembly(plan, scene.fragments, tmp_path / "plan.png", scene.poses)
    assert cv2.imread(str(tmp_path / "plan.png")).shape == img.shape


def test_groups_by_parent_and_reports_unplaceable(rng: np.random.Generator) -> None:
    scene = cut_disc(rng, n_pieces=2)
    frags = dict(scene.fragments)
    # A stray fragment of another object that mates with nothing.
    stray = random_polygon(rng, 12.0)
    frags["stray"] = FusedContour.from_points(stray)
    parents = {"p0": "dish", "p1": "dish", "stray": "cup"}
    pairs = compute_pair_matches(frags, parents)
    assert set(pairs) == {("p0", "p1")}  # no cross-object pairs are even tried
    plan = plan_assembly(frags, pairs=pairs, parents=parents)
    assert "stray" in plan.unplaced
    (asm,) = plan.assemblies
    assert asm.parent_object == "dish" and {p.id for p in asm.placements} == {"p0", "p1"}
    errs = assembly_errors(asm, scene.poses, scene.fragments)
    assert all(r < 2.0 and t < 1.0 for r, t in errs.values())
    # A moved copy of the same stray is still unknown to the plan: no forced placement.
    frags["stray2"] = FusedContour.from_points(stray @ make_transform(0.3)[:2, :2].T)
    assert "stray2" in plan_assembly(frags, parents={**parents, "stray2": "mug"}).unplaced


def _square(x0: float) -> FusedContour:
    s = np.linspace(0.0, 20.0, 41)[:-1]
    edge = [np.column_stack([s, np.zeros_like(s)]), np.column_stack([np.full_like(s, 20.0), s]),
            np.column_stack([20.0 - s, np.full_like(s, 20.0)]), np.column_stack([np.zeros_like(s), 20.0 - s])]
    return FusedContour.from_points(np.concatenate(edge) + [x0, 0.0])


def _pair(T: np.ndarray, total: float) -> PairMatch:
    return PairMatch(T, ScoreBreakdown(total, None, None, total, 1.0, 20.0, 0.0, 40), True, "", 1)


@pytest.mark.parametrize("check", [True, False])
def test_a_placement_that_interpenetrates_an_earlier_one_is_not_taken(check: bool) -> None:
    # Three squares side by side, each in its own frame at the origin: a | b | c. The a-c match is
    # the strongest but wrong: it puts c exactly where b already is.
    frags = {k: _square(0.0) for k in "abc"}
    pairs = {("a", "b"): _pair(make_transform(0.0, 20.0, 0.0), 0.95),
             ("b", "c"): _pair(make_transform(0.0, 20.0, 0.0), 0.80),
             ("a", "c"): _pair(make_transform(0.0, 20.0, 0.0), 0.90)}
    cfg = AssemblyConfig(max_global_overlap=0.05 if check else None)
    (asm,) = plan_assembly(frags, pairs=pairs, config=cfg).assemblies
    poses = {p.id: p.transform for p in asm.placements}
    rel = np.linalg.inv(poses["a"]) @ poses["c"]
    if check:
        assert np.allclose(rel[:2, 2], [40.0, 0.0], atol=1e-6)  # through b, beside it
    else:
        assert np.allclose(rel[:2, 2], [20.0, 0.0], atol=1e-6)  # the wrong match, on top of b


@pytest.mark.parametrize("face_confirm", [0.5, None])
def test_a_pair_whose_faces_interlock_outranks_a_faceless_junction_pose(face_confirm: float | None) -> None:
    # a | b | c side by side. The true mates a-b and b-c are scored with interlocking faces (0.70, 0.84)
    # by the segment search; a stranger junction pose a-c (c put 20 mm above a) has no facing patches
    # and a high outline score. Junction matches weigh x2 in the tree, so on weights alone the stranger wins
    # (the negative control, face_confirm=None): the failure of the demo's tuning seed 103.
    frags = {"a": _square(0.0), "b": _square(0.0), "c": _square(0.0)}
    ab = _pair(make_transform(0.0, 20.0, 0.0), 0.80)
    bc = _pair(make_transform(0.0, 20.0, 0.0), 0.80)
    ab.scores.face, bc.scores.face = 0.70, 0.84
    ac = _pair(make_transform(0.0, 0.0, 20.0), 0.72)
    ac.method = "junctions"
    cfg = AssemblyConfig(face_confirm=face_confirm, max_global_overlap=None)
    (asm,) = plan_assembly(frags, pairs={("a", "b"): ab, ("b", "c"): bc, ("a", "c"): ac}, config=cfg).assemblies
    poses = {p.id: p.transform for p in asm.placements}
    rel = np.linalg.inv(poses["a"]) @ poses["c"]
    if face_confirm is not None:
        assert asm.anchor == "b" and np.allclose(rel[:2, 2], [40.0, 0.0], atol=1e-6)  # through b
    else:
        assert np.allclose(rel[:2, 2], [0.0, 20.0], atol=1e-6)  # the stranger's pose


def test_face_confirm_out_of_range_is_refused() -> None:
    with pytest.raises(ValueError, match="face_confirm"):
        AssemblyConfig(face_confirm=1.5)
