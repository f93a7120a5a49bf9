"""benchmarks/bench_match_speed.py: the before/after comparison (the matching itself runs in subprocesses)."""
from __future__ import annotations

import pytest


def _side(cpu: float, total: float) -> dict:
    return {"p": {"cpu_s": cpu, "wall_s": cpu, "n_pairs": 4, "placed": 1.0, "pairs": [["a", "b", total, 0.1, 0.2]],
                  "false": [0.3]}}


def test_ratio_per_object_and_a_changed_result_is_flagged(bench_module) -> None:
    ex = bench_module("bench_match_speed")
    (row,) = ex.compare(_side(8.0, 0.7), _side(4.0, 0.7))
    assert row["ratio"] == 2.0 and row["cpu_s_per_pair_after"] == 1.0 and row["identical_pair_results"]
    (row,) = ex.compare(_side(8.0, 0.7), _side(4.0, 0.7000001))
    assert not row["identical_pair_results"]


def test_an_unknown_revision_names_the_option(bench_module) -> None:
    ex = bench_module("bench_match_speed")
    with pytest.raises(SystemExit, match="--before"):
        ex.main(["--before", "no-such-rev-xyz", "--objects", "x"])
