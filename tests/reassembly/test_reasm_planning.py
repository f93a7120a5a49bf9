"""reassembly.planning: which pieces to turn over and in which order to move them (pure, table mm)."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.geometry import signed_area
from reassembly.planning import choose_turn_over, placement_order, reflect_about_line


def _square_mm(x0: float, y0: float, side: float = 20.0) -> list[list[float]]:
    s = np.linspace(0.0, side, 21)[:-1]
    pts = np.concatenate([np.column_stack([s, 0 * s]), np.column_stack([0 * s + side, s]),
                          np.column_stack([side - s, 0 * s + side]), np.column_stack([0 * s, side - s])])
    return (pts + [x0, y0]).tolist()


def _move(dx: float) -> list[list[float]]:
    return [[1.0, 0.0, dx], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def _plan(b_dx: float) -> dict:
    """Anchor, then a onto where b lies now, then b by ``b_dx``."""
    contours = {"anchor": {"fused_mm": _square_mm(0, 0)}, "a": {"fused_mm": _square_mm(100, 0)},
                "b": {"fused_mm": _square_mm(50, 0)}}
    return {"assemblies": [{"placements": [{"id": "anchor", "order": 0, "transform": _move(0)},
                                           {"id": "a", "order": 1, "transform": _move(-50.0)},
                                           {"id": "b", "order": 2, "transform": _move(b_dx)}]}],
            "turn_over": {}, "contours": contours}


def test_reflect_about_line_is_an_involution_that_keeps_the_line() -> None:
    pts = np.array(_square_mm(3.0, -4.0))
    foot, d = np.array([5.0, 1.0]), np.array([0.6, 0.8])
    once = reflect_about_line(pts, foot, d, keep_order=True)
    np.testing.assert_allclose(reflect_about_line(once, foot, d, keep_order=True), pts, atol=1e-9)
    on_line = foot + np.outer([-2.0, 0.0, 7.0], d)
    np.testing.assert_allclose(reflect_about_line(on_line, foot, d, keep_order=True), on_line, atol=1e-12)
    assert signed_area(reflect_about_line(pts, foot, d)) > 0  # a contour comes back CCW


def test_placement_order_never_lands_on_a_piece_still_lying_there() -> None:
    """Plan order a, b: a's target is where b lies now, so b moves first; the anchor does not move."""
    order, warnings, _ = placement_order(_plan(-30.0), {})
    assert [p["id"] for p in order] == ["b", "a"] and warnings == []


def test_a_mutual_block_without_room_keeps_the_plan_order_with_a_warning() -> None:
    order, warnings, _ = placement_order(_plan(50.0), {})
    assert [p["id"] for p in order] == ["a", "b"] and len(warnings) == 1 and warnings[0].startswith("a:")


def test_a_mutual_block_with_room_parks_a_piece_and_moves_its_grasp() -> None:
    """a is parked first, b moves onto a's old spot, then a goes from the parking spot to b's old spot:
    its transform composed with the park's inverse, its grasp line moved with it."""
    plan = _plan(50.0)
    grasps = {"a": (np.array([110.0, 10.0]), np.array([0.0, 1.0])), "b": (np.array([60.0, 10.0]), np.array([0.0, 1.0]))}
    area = (np.array([-400.0, -400.0]), np.array([400.0, 400.0]))
    order, warnings, after = placement_order(plan, grasps, area_mm=area)
    assert [(p["id"], bool(p.get("park"))) for p in order] == [("a", True), ("b", False), ("a", False)]
    assert warnings == []
    park, final = np.asarray(order[0]["transform"]), np.asarray(order[2]["transform"])
    assert np.allclose(final @ park, _move(-50.0))  # the same end pose as the plan's
    np.testing.assert_allclose(after["a"][0], park[:2, :2] @ [110.0, 10.0] + park[:2, 2])
    assert order[2]["grasp"] is after["a"] and order[0]["grasp"] is grasps["a"]  # picked where it lies
    assert after["b"] is grasps["b"]
    assert np.allclose(plan["assemblies"][0]["placements"][1]["transform"], _move(-50.0))  # plan untouched


def test_a_turned_piece_is_checked_with_its_reflected_footprint() -> None:
    """A piece the plan turns over lands as its footprint reflected about its grasp line: the anchor
    (turned over, so it moves) is reflected onto where ``b`` lies, so ``b`` moves first."""
    plan = {"assemblies": [{"placements": [{"id": "anchor", "order": 0, "transform": _move(0)},
                                           {"id": "b", "order": 1, "transform": _move(100.0)}]}],
            "turn_over": {"anchor": True}, "footprints_mm": {"anchor": _square_mm(0, 0), "b": _square_mm(-40, 0)}}
    grasp = {"anchor": (np.array([0.0, 0.0]), np.array([0.0, 1.0]))}  # reflection about x = 0: onto x in [-20, 0]
    order, warnings, _ = placement_order(plan, grasp)
    assert [p["id"] for p in order] == ["b", "anchor"] and warnings == []
    order, _, _ = placement_order({**plan, "turn_over": {}}, grasp)  # not turned: the anchor stays
    assert [p["id"] for p in order] == ["b"]


def test_without_footprints_the_plan_order_is_kept() -> None:
    plan = _plan(-30.0)
    plan.pop("contours")
    order, warnings, _ = placement_order(plan, {})
    assert [p["id"] for p in order] == ["a", "b"] and warnings == []


@pytest.fixture(scope="module")
def two_mates() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Two pieces of a cut disc, each with its outline turned over about a line through its centre."""
    from reassembly.synth import cut_disc

    sc = cut_disc(np.random.default_rng(3), n_pieces=2, spacing_mm=0.5)
    lying = {i: sc.world_contours[i] for i in sorted(sc.world_contours)}
    turned = {i: reflect_about_line(c, c.mean(axis=0), np.array([0.6, 0.8])) for i, c in lying.items()}
    return lying, turned


def test_choose_turn_over_keeps_pieces_lying_the_same_face_up(two_mates) -> None:
    lying, turned = two_mates
    faces, pairs = choose_turn_over(lying, turned)
    assert faces == {"p0": False, "p1": False}
    assert len(pairs) == 1 and pairs[0]["opposite"] is False and pairs[0]["tree"] is True


def test_choose_turn_over_turns_the_piece_lying_face_down(two_mates) -> None:
    """p0 lies the other face up; the root (the best-connected piece, ties to the larger id: p1) is
    never turned, so p0 is."""
    lying, turned = two_mates
    faces, pairs = choose_turn_over({**lying, "p0": turned["p0"]}, {**turned, "p0": lying["p0"]})
    assert faces == {"p0": True, "p1": False} and pairs[0]["opposite"] is True


def test_choose_turn_over_turns_nothing_without_an_accepted_match() -> None:
    from reassembly.synth import random_polygon

    rng = np.random.default_rng(0)
    a, b = random_polygon(rng, 15.0), random_polygon(rng, 15.0) + 200.0
    square = np.array(_square_mm(0, 0))
    faces, pairs = choose_turn_over({"a": a, "b": square}, {"a": a[::-1], "b": b})
    assert pairs == [] and faces == {"a": False, "b": False}
