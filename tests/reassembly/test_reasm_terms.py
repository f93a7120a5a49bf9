"""Score terms are pluggable: a registered term with a weight enters S(T) and the breakdown, nothing else changes."""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from reassembly.geometry import invert_transform
from reassembly.matching import MatchConfig, match_pair, score_transform
from reassembly.matching.edgeset import edge_set_from_contour
from reassembly.matching.flip import complement_gradients
from reassembly.matching.terms import Contact, register_term, registered_terms, unregister_term
from reassembly.synth import cut_disc


@pytest.fixture
def dummy_term() -> Iterator[list[Contact]]:
    """A term that scores the share of A's points in contact, and remembers every contact it saw."""
    seen: list[Contact] = []

    @register_term("dummy_share")
    def _share(c: Contact) -> float:
        seen.append(c)
        return float(c.touching.mean())

    yield seen
    unregister_term("dummy_share")


def _halves(rng: np.random.Generator):
    scene = cut_disc(rng, n_pieces=2)
    A = edge_set_from_contour(complement_gradients(scene.fragments["p0"]))
    B = edge_set_from_contour(scene.fragments["p1"])
    truth = invert_transform(scene.poses["p0"]) @ scene.poses["p1"]
    return scene, A, B, truth


def test_builtin_terms_are_registered() -> None:
    assert {"edge", "grad", "height"} <= set(registered_terms())


def test_a_registered_term_enters_the_total_with_its_weight(rng: np.random.Generator,
                                                            dummy_term: list[Contact]) -> None:
    _, A, B, truth = _halves(rng)
    base = score_transform(A, B, truth, MatchConfig())
    assert "extra" not in base.as_dict()  # the paper's terms only: the record keeps its old shape
    cfg = MatchConfig(w_edge=0.3, w_grad=0.2, w_height=0.2, extra_terms={"dummy_share": 0.3})
    s = score_transform(A, B, truth, cfg)
    assert dummy_term and dummy_term[-1].T is truth
    share = s.extra["dummy_share"]
    assert share == pytest.approx(s.n_contact / len(A.points))
    assert s.as_dict()["extra"] == {"dummy_share": share}
    expected = 0.3 * s.edge + 0.2 * s.grad + 0.2 * s.height + 0.3 * share
    assert s.total == pytest.approx(expected, abs=1e-12)
    assert (s.edge, s.grad, s.height) == (base.edge, base.grad, base.height)


def test_the_matcher_uses_a_registered_term(rng: np.random.Generator, dummy_term: list[Contact]) -> None:
    scene, *_ = _halves(rng)
    cfg = MatchConfig(w_edge=0.3, w_grad=0.2, w_height=0.2, extra_terms={"dummy_share": 0.3})
    m = match_pair(scene.fragments["p0"], scene.fragments["p1"], cfg)
    assert m.accepted, m.reason
    assert "dummy_share" in m.scores.extra and len(dummy_term) > 1


def test_the_paper_weights_alone_reproduce_the_old_total(rng: np.random.Generator) -> None:
    _, A, B, truth = _halves(rng)
    cfg = MatchConfig()
    s = score_transform(A, B, truth, cfg)
    assert s.total == pytest.approx(cfg.w_edge * s.edge + cfg.w_grad * s.grad + cfg.w_height * s.height, abs=1e-12)


@pytest.mark.parametrize("kw, field", [
    ({"extra_terms": {"dummy_share": 0.5}}, "extra_terms"),  # sum 1.5
    ({"w_edge": 0.2, "extra_terms": {"dummy_share": -0.2}}, "extra_terms"),
    ({"w_edge": 0.2, "extra_terms": {"edge": 0.2}}, "extra_terms"),
    ({"w_edge": 0.2, "extra_terms": {"dummy_share": "0.2"}}, "extra_terms"),
])
def test_bad_term_weights_are_one_line_naming_the_field(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"MatchConfig\.{field}: ") as e:
        MatchConfig(**kw)
    assert "\n" not in str(e.value)


def test_an_unknown_term_is_refused_by_name(rng: np.random.Generator) -> None:
    _, A, B, truth = _halves(rng)
    cfg = MatchConfig(w_edge=0.2, extra_terms={"no_such_term": 0.2})
    with pytest.raises(ValueError, match="MatchConfig.extra_terms: unknown score term 'no_such_term'"):
        score_transform(A, B, truth, cfg)


def test_register_refuses_a_clash_and_a_bad_name() -> None:
    with pytest.raises(ValueError, match="already registered"):
        register_term("edge")(lambda c: 0.0)
    with pytest.raises(ValueError, match="identifier"):
        register_term("not a name")
    with pytest.raises(ValueError, match="paper's terms"):
        unregister_term("grad")
