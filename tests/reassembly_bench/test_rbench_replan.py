"""benchmarks/replan_demo_runs.py: a finished demo run re-planned on what it logged reproduces its own
report with the same matcher, moves with another, and refuses folders that hold no runs."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One demo run on the asymmetric toy scene, laid out as bench_demo_seeds does (NAME/clean/s0)."""
    from hardware.demo import main
    from hardware.sim.scene_builder import write_toy_dataset

    root = tmp_path_factory.mktemp("replan")
    data = write_toy_dataset(root / "scene", np.random.default_rng(7), n_fragments=3, apex=(0.009, -0.006))
    assert main(["--dataset", str(data), "--out", str(root / "runs" / "clean" / "s0"), "--seed", "0", "--oracle",
                 "-q"]) == 0
    return root / "runs"


@pytest.mark.slow
def test_replan_reproduces_the_run_and_moves_with_the_matcher(toy_run: Path, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch, bench_module) -> None:
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path))
    rp = bench_module("replan_demo_runs")
    assert rp.main([str(toy_run), "--name", "same", "--modes", "clean"]) == 0
    same = json.loads((tmp_path / "same.json").read_text())["figures"]["modes"]["clean"]
    report = json.loads((toy_run / "clean" / "s0" / "report.json").read_text())
    row = same["per_run"]["runs/clean/s0"]
    assert row["within"] == report["matching_in_index_frame"]["within_1mm_2deg"]
    logged = {(p["a"], p["b"]): p for p in report["pairs"]["per_pair"]}
    assert len(row["pairs"]) == len(logged) > 0
    for p in row["pairs"]:
        assert p["total"] == pytest.approx(logged[(p["a"], p["b"])]["total"], abs=1e-3)
        assert p["right"] == logged[(p["a"], p["b"])]["right"] and p["grade"] == logged[(p["a"], p["b"])]["grade"]
    # Another matcher: the face term off changes every pair's total on a scene whose faces were pressed.
    assert rp.main([str(toy_run), "--name", "nofaceweight", "--modes", "clean", "--match-set", "face_weight=0.0"]) == 0
    other = json.loads((tmp_path / "nofaceweight.json").read_text())["figures"]["modes"]["clean"]["per_run"]
    assert any(abs(p["total"] - q["total"]) > 1e-3 for p, q in zip(other["runs/clean/s0"]["pairs"], row["pairs"],
                                                                    strict=True))
    with pytest.raises(SystemExit, match="runs: no MODE/sN/report.json"):
        rp.main([str(tmp_path), "--name", "none"])
