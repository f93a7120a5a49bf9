"""The table-I report of ``training.evaluate``: suites, pooled groups, markdown layout, strict JSON."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from training import evaluate
from training.datamodules.toy import make_toy_dataset


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory: pytest.TempPathFactory, save_tiny_checkpoint) -> Path:
    """An untrained 1-block TransFragNet at 32x32: the report's plumbing does not need a good model."""
    return save_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.ckpt", seed=7)


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A make_seg_testsets.py-shaped root: two named sets and three lux levels, listed out of order."""
    root = tmp_path_factory.mktemp("suite")
    sets = {"test_synthetic": {"role": "held-out scenes"}, "test_backgrounds": {"role": "held-out backgrounds"},
            "test_illum_6000": {"lux": 6000.0}, "test_illum_400": {"lux": 400.0}, "test_illum_1000": {"lux": 1000.0}}
    for i, name in enumerate(sets):
        make_toy_dataset(root / name, "ours", n=2, size=(32, 32), seed=i)
    (root / "testsets.json").write_text(json.dumps({"f_ref": 0.08, "sets": sets}))
    return root


def _rec(iou: float, corners: list[float]) -> dict:
    return {"stem": "x", "iou": iou, "corner_px": corners, "missed": 1, "spurious": 0}


def test_summarize_pools_every_image_and_fragment_equally() -> None:
    s = evaluate.summarize([_rec(1.0, [2.0]), _rec(0.0, []), _rec(0.5, [4.0, 6.0])])
    assert s["n_images"] == 3 and s["mean_iou"] == pytest.approx(0.5)
    assert s["corner_px_mean"] == pytest.approx(4.0) and s["fragments_matched"] == 3
    assert s["fragments_missed"] == 3
    empty = evaluate.summarize([_rec(0.2, [])])
    assert math.isnan(empty["corner_px_mean"])


def test_suite_sets_orders_illumination_dim_to_bright(suite: Path) -> None:
    sets, groups, info = evaluate.suite_sets(suite)
    assert list(sets) == ["synthetic", "backgrounds", "illum_400", "illum_1000", "illum_6000"]
    assert groups == {"illumination": ["illum_400", "illum_1000", "illum_6000"]}
    assert info["illum_1000"]["lux"] == 1000.0 and sets["synthetic"] == str(suite / "test_synthetic")


def test_suite_without_manifest_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert evaluate.main(["--model", "m=x.ckpt", "--suite", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "testsets.json" in capsys.readouterr().err


def test_markdown_table_and_group_subtable() -> None:
    res = {"mean_iou": 0.5, "corner_px_mean": float("nan")}
    report = {"test_sets": ["synthetic", "illum_400", "illum_6000"], "groups": {"illumination": ["illum_400",
                                                                                                 "illum_6000"]},
              "test_set_info": {"illum_400": {"lux": 400.0}, "illum_6000": {"lux": 6000.0}},
              "results": {"ours": {k: res for k in ("synthetic", "illum_400", "illum_6000", "illumination")}},
              "models": {"ours": {"seed": 3, "sha256": "ab" * 32}}}
    md = evaluate.to_markdown(report)
    head = md.splitlines()[0]
    assert "synthetic (IoU)" in head and "illumination (IoU)" in head and "illum_400" not in head
    assert "illum_400 (400 lx) (IoU)" in md and "| ours | 0.5000 | 0.5000 | n/a | n/a |" in md
    assert "training seed 3" in md
    # an old-style report (no groups, no info) still renders
    old = {"test_sets": ["a"], "results": {"m": {"a": {"mean_iou": 0.25, "corner_px_mean": 1.5}}}}
    assert "| m | 0.2500 | 1.50 |" in evaluate.to_markdown(old)


def test_models_from_bench_result(tmp_path: Path) -> None:
    p = tmp_path / "seg_budget.json"
    p.write_text(json.dumps({"figures": {"results": {"transfragnet": {"checkpoint": "/abs/a.ckpt"},
                                                     "reference_fpn": {"checkpoint": "outputs/b.ckpt"}}}}))
    got = evaluate.models_from_results(p)
    assert got["transfragnet"] == "/abs/a.ckpt" and got["reference_fpn"].endswith("outputs/b.ckpt")
    assert Path(got["reference_fpn"]).is_absolute()


def test_bad_group_is_refused(tiny_ckpt: Path, suite: Path, tmp_path: Path) -> None:
    argv = ["--model", f"m={tiny_ckpt}", "--test-set", f"a={suite / 'test_synthetic'}", "--out", str(tmp_path)]
    assert evaluate.main([*argv, "--group", "g=a,nope"]) == 2
    assert evaluate.main([*argv, "--group", "a=a"]) == 2


def test_suite_report_end_to_end(tiny_ckpt: Path, suite: Path, tmp_path: Path) -> None:
    out = tmp_path / "rep"
    assert evaluate.main(["--model", f"ours={tiny_ckpt}", "--model", f"again={tiny_ckpt}", "--suite", str(suite),
                          "--max-images", "1", "--out", str(out)]) == 0
    text = (out / "report.json").read_text()
    assert "NaN" not in text  # strict JSON: no matched fragment gives null, not NaN
    report = json.loads(text)
    assert report["groups"]["illumination"] == ["illum_400", "illum_1000", "illum_6000"]
    res = report["results"]["ours"]
    assert res["synthetic"]["n_images"] == 1 and res["illumination"]["n_images"] == 3
    pooled = np.mean([res[s]["mean_iou"] for s in ("illum_400", "illum_1000", "illum_6000")])
    assert res["illumination"]["mean_iou"] == pytest.approx(pooled)  # one image per set: pooled == mean
    assert report["test_set_info"]["illum_6000"]["lux"] == 6000.0
    assert report["test_set_info"]["synthetic"]["dataset_seeds"] == []  # toy meta has no generator seed
    assert report["models"]["ours"]["seed"] == 7
    md = (out / "report.md").read_text()
    assert "| ours |" in md and "| again |" in md and "**illumination**" in md
