"""MatchConfig overrides from FIELD=VALUE items (the --match-set of the demo, the replay and exp5 tools)."""
import pytest

from reassembly.matching.config import MatchConfig, with_overrides


def test_overrides_take_each_fields_own_type_and_leave_the_rest():
    base = MatchConfig()
    cfg = with_overrides(base, ["face_refine=false", "face_weight=0.7", "icp_max_iter=12"])
    assert cfg.face_refine is False and cfg.face_weight == 0.7 and cfg.icp_max_iter == 12
    assert isinstance(cfg.icp_max_iter, int)
    assert cfg.band_mm == base.band_mm and base.face_refine is True  # the base is not changed
    assert with_overrides(base, []) == base


@pytest.mark.parametrize("items, message", [
    (["nope=1"], "'nope=1' is not FIELD=VALUE"),
    (["face_weight"], "is not FIELD=VALUE"),
    (["face_refine=yes"], "face_refine takes a bool, got 'yes'"),
    (["icp_max_iter=many"], "icp_max_iter takes a int"),
    (["face_weight=2"], "MatchConfig.face_weight: must lie in [0, 1]"),
])
def test_bad_overrides_fail_in_one_line_naming_the_field(items, message):
    with pytest.raises(ValueError) as e:
        with_overrides(MatchConfig(), items)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_exp5_screen_refuses_a_variant_without_a_name_or_with_a_bad_field(bench_module):
    screen = bench_module("screen_exp5_match")
    name, items, cfg = screen.parse_variant("nr:face_refine=false")
    assert (name, items) == ("nr", ["face_refine=false"]) and cfg == MatchConfig(face_refine=False)
    for bad in ("face_refine=false", "x:nope=1"):
        with pytest.raises(SystemExit):
            screen.parse_variant(bad)
