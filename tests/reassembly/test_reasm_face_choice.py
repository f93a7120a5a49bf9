"""How the matcher picks its winner when face patches are given (pairwise._pick)."""
from __future__ import annotations

import pytest

from reassembly.matching.config import MatchConfig
from reassembly.matching.pairwise import _Candidate, _pick


def _cands() -> list[_Candidate]:
    # mixed key = 0.5 outline + 0.5 face (coverage 1): the near-right pose wins on the mixed score
    right = _Candidate(0.5 * 0.70 + 0.5 * 0.86, 0.70, 0.86, ("right",))
    near = _Candidate(0.5 * 0.62 + 0.5 * 0.95, 0.62, 0.95, ("near",))
    wrong = _Candidate(0.5 * 0.80 + 0.5 * 0.20, 0.80, 0.20, ("wrong",))
    untouched = _Candidate(0.75, 0.75, None, ("untouched",))
    return [wrong, near, right, untouched]


def test_mixed_score_alone_prefers_the_near_right_pose() -> None:
    assert _pick(_cands(), MatchConfig(face_choose_margin=0.0)).payload == ("near",)


def test_faces_choose_where_and_the_outline_the_pose() -> None:
    cfg = MatchConfig(face_choose_margin=0.1)
    assert _pick(_cands(), cfg).payload == ("right",)
    # Faces that do not interlock anywhere (best face below face_choose_min) do not choose.
    weak = [_Candidate(c.key, c.outline_key, None if c.face is None else 0.3 * c.face, c.payload) for c in _cands()]
    assert _pick(weak, cfg).payload == _pick(weak, MatchConfig(face_choose_margin=0.0)).payload


def test_bad_margin_is_one_line() -> None:
    with pytest.raises(ValueError, match="face_choose_margin"):
        MatchConfig(face_choose_margin=1.5)
