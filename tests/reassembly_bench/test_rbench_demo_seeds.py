"""benchmarks/bench_demo_seeds.py: the demo over seeds, resumable, with seed-cluster intervals.

The demo itself is replaced by a fake that writes a report (a real run is ~45 s; tests/hardware runs it)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def _report(within: int, expected: int, mates: list[float], strangers: list[float]) -> dict:
    pairs = [{"grade": "mate", "total": v} for v in mates] + [{"grade": "stranger", "total": v} for v in strangers]
    per = [{"translation_mm": 0.5 if i < within else 1.5, "rotation_deg": 0.5} for i in range(expected)]
    return {"placement": {"within_1mm_2deg": within, "expected_placements": expected, "per_fragment": per},
            "matching_in_index_frame": {"within_1mm_2deg": expected, "placeable": expected},
            "alignment": {"median_rms_mm": 0.1 * expected}, "pairs": {"per_pair": pairs}}


def test_seed_lists_parse_and_bad_ones_name_the_option(bench_module) -> None:
    ex = bench_module("bench_demo_seeds")
    assert ex.parse_seeds("0-2,7,1") == [0, 1, 2, 7]
    for bad in ("x", "4-2", ""):
        with pytest.raises(SystemExit, match="--seeds"):
            ex.parse_seeds(bad)


def test_pooled_shares_and_a_seed_cluster_interval(bench_module) -> None:
    ex = bench_module("bench_demo_seeds")
    rows = {0: ex.seed_row(_report(3, 3, [0.9, 0.8], [0.2])), 1: ex.seed_row(_report(0, 4, [0.7], [0.3, 0.1])),
            2: ex.seed_row(_report(2, 2, [0.6], [0.4]))}
    out = ex.summarise(rows, np.random.default_rng(0))
    assert out["placed"] == "5 of 9" and out["placed_share"] == pytest.approx(5 / 9)
    lo, hi = out["placed_ci95"]
    # Seed 1 places nothing and seeds 0 and 2 everything: resampling seeds spans most of [0, 1].
    assert lo < 5 / 9 < hi and lo <= 0.3 and hi >= 0.8
    assert out["matching_alone"] == "9 of 9" and out["pair_auc_mates_vs_strangers"]["auc"] == 1.0
    assert out["alignment_median_rms_mm_per_seed"]["max"] == pytest.approx(0.4)
    err = out["placement_error"]
    assert err["n"] == 9 and err["share_within_1mm_2deg"] == pytest.approx(5 / 9)
    assert err["share_within_2mm_4deg"] == 1.0
    # One scene gives no interval: its pieces are not independent draws.
    assert ex.summarise({0: rows[0]}, np.random.default_rng(0))["placed_ci95"] is None


def _fake_demo(calls: list[list[str]]):
    def run(args: list[str], log: Path) -> None:
        calls.append(args)
        out = Path(args[args.index("--out") + 1])
        out.mkdir(parents=True, exist_ok=True)
        if "--dataset" not in args:
            (out / "scene").mkdir()
        seed = int(args[args.index("--seed") + 1])
        (out / "report.json").write_text(json.dumps(_report(seed % 3, 2, [0.9], [0.1])))
    return run


def test_runs_resume_and_rerun_when_their_arguments_change(tmp_path: Path, monkeypatch, bench_module) -> None:
    ex = bench_module("bench_demo_seeds")
    calls: list[list[str]] = []
    monkeypatch.setattr(ex, "_demo", _fake_demo(calls))
    ex.run_one(tmp_path, "a", 3, "noisy", [])
    assert len(calls) == 2 and "--mask-noise-mm" in calls[1]  # the scene, then the run on it
    ex.run_one(tmp_path, "a", 3, "noisy", [])
    assert len(calls) == 2  # finished with the same arguments: kept
    ex.run_one(tmp_path, "a", 3, "noisy", ["--no-faces"])
    assert len(calls) == 3 and calls[2][-1] == "--no-faces"  # other arguments: redone, scene reused
    run = tmp_path / "a" / "noisy" / "s3"
    (run / "bench_args.json").unlink()  # killed before its stamp, its database half written
    (run / "rig").mkdir()
    (run / "rig" / "fragments.sqlite").write_bytes(b"half")
    ex.run_one(tmp_path, "a", 3, "noisy", ["--no-faces"])
    assert len(calls) == 4 and not (run / "rig").exists()  # redone in a fresh folder


def test_scene_args_reach_the_scene_run_and_one_work_folder_holds_one_set(tmp_path: Path, monkeypatch,
                                                                           bench_module) -> None:
    ex = bench_module("bench_demo_seeds")
    calls: list[list[str]] = []
    monkeypatch.setattr(ex, "_demo", _fake_demo(calls))
    ex.check_scene_args(tmp_path, ["--fragments", "5", "9"])
    ex.run_one(tmp_path, "a", 1, "clean", [], ["--fragments", "5", "9"])
    assert calls[0][-3:] == ["--fragments", "5", "9"] and "--fragments" not in calls[1]  # the scene run only
    ex.check_scene_args(tmp_path, ["--fragments", "5", "9"])  # the same set again: fine
    with pytest.raises(SystemExit, match="--scene-arg"):
        ex.check_scene_args(tmp_path, [])
    # Scenes made before the stamp existed count as made without arguments.
    old = tmp_path / "old"
    (old / "scenes" / "s0" / "scene").mkdir(parents=True)
    ex.check_scene_args(old, [])
    with pytest.raises(SystemExit, match="--scene-arg"):
        ex.check_scene_args(old, ["--fragments", "5", "9"])


def test_main_writes_the_figures_per_mode_and_the_contact_sheet(tmp_path: Path, monkeypatch, bench_module) -> None:
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path / "results"))
    ex = bench_module("bench_demo_seeds")
    calls: list[list[str]] = []
    monkeypatch.setattr(ex, "_demo", _fake_demo(calls))
    assert ex.main(["--seeds", "0-2", "--work", str(tmp_path / "w"), "--name", "t"]) == 0
    assert len(calls) == 3 + 6  # three scenes, two modes each
    doc = json.loads((tmp_path / "results" / "t.json").read_text())
    assert doc["command"] and doc["machine"]["cpu_count"] >= 1
    fig = doc["figures"]
    assert fig["seeds"] == [0, 1, 2] and set(fig["modes"]) == {"clean", "noisy"}
    assert fig["modes"]["noisy"]["demo_flags"] == ["--mask-noise-mm", "0.75"]
    assert fig["modes"]["clean"]["placed"] == "3 of 6"  # seed % 3 pieces within: 0 + 1 + 2
    assert (tmp_path / "results" / "t.png").is_file()  # blank tiles: the fake writes no report picture


def test_pooling_two_draws_keeps_each_seed_one_cluster(tmp_path: Path, monkeypatch, bench_module) -> None:
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path / "results"))
    ex = bench_module("bench_demo_seeds")
    monkeypatch.setattr(ex, "_demo", _fake_demo([]))
    w = str(tmp_path / "w")
    assert ex.main(["--seeds", "0-2", "--work", w, "--name", "d0", "--modes", "clean"]) == 0
    assert ex.main(["--seeds", "1-3", "--work", w, "--name", "d1", "--modes", "clean",
                    "--demo-arg=--index-relief-draw", "--demo-arg=1"]) == 0
    assert ex.main(["--pool", "d0", "d1", "--name", "both", "--modes", "clean"]) == 0
    fig = json.loads((tmp_path / "results" / "both.json").read_text())["figures"]
    c = fig["modes"]["clean"]
    assert fig["seeds"] == [0, 1, 2, 3] and fig["pooled_from"] == ["d0", "d1"]
    # seed % 3 within of 2 per run: seeds 0, 1, 2 from d0 and 1, 2, 3 from d1.
    assert c["placed"] == "6 of 12" and c["per_seed"]["1"]["runs"] == 2 and c["per_seed"]["1"]["within"] == 2
    assert c["pairs"] == {"mates": 6, "strangers": 6}
    with pytest.raises(SystemExit, match="noisy"):
        ex.main(["--pool", "d0", "--name", "x"])  # d0 ran clean only


def test_placeable_share_counts_only_pieces_with_a_mate_and_leaves_the_other_intervals_alone(bench_module) -> None:
    ex = bench_module("bench_demo_seeds")
    reps = [_report(3, 4, [0.9], [0.2]), _report(1, 3, [0.7], [0.3]), _report(2, 2, [0.6], [0.4])]
    reps[0]["matching_in_index_frame"]["placeable"] = 3  # one piece of seed 0 has no mate on the table
    reps[1]["matching_in_index_frame"]["placeable"] = 2
    rows = {s: ex.seed_row(r) for s, r in enumerate(reps)}
    out = ex.summarise(rows, np.random.default_rng(0))
    assert out["placed"] == "6 of 9" and out["placed_of_placeable"] == "6 of 7"
    assert out["placed_of_placeable_share"] == pytest.approx(6 / 7)
    lo, hi = out["placed_of_placeable_ci95"]
    assert lo <= 6 / 7 <= hi <= 1.0
    # Its own stream: the placed interval is what the same generator gave before the share existed.
    rng = np.random.default_rng(0)
    placed = {s: (rows[s]["within"], rows[s]["expected"]) for s in rows}
    assert out["placed_ci95"] == ex.bootstrap_share(placed, rng)
