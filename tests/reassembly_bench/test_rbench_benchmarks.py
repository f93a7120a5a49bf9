"""The three benchmark scripts run end to end in --quick mode and write their figures."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _load(name: str):
    sys.path.insert(0, str(BENCH))
    sys.modules.pop("common", None)  # re-read TRANSFRAG_BENCH_RESULTS
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name,result", [("bench_exp4_partial", "exp4_partial_quick")])
def test_exp4_quick(name: str, result: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path))
    assert _load(name).main(["--quick"]) == 0
    assert (tmp_path / f"{result}.png").exists()
    fig = json.loads((tmp_path / f"{result}.json").read_text())["figures"]
    assert "paper" in fig and fig["seed"] == 4
    s = fig["clean"]["summary"]
    assert s["n_matches"] >= 1 and 0.0 < s["iou_mean"] <= 1.0


def test_object_checkpoints_are_reused_only_with_the_same_settings_and_code(tmp_path: Path) -> None:
    common = _load("common")
    settings = {"seed": 5, "code": common.source_fingerprint("reassembly")}
    parts = common.ObjectParts(tmp_path / ".p.parts", settings)
    parts.save(3, {"placed": 4}, None)
    assert common.ObjectParts(tmp_path / ".p.parts", dict(settings)).load(3) == ({"placed": 4}, None)
    assert parts.load(2) is None  # never computed
    # Other code (or other settings) wrote it: recomputed, not reused.
    other = {**settings, "code": common.source_fingerprint("reassembly", "simworld")}
    assert other["code"] != settings["code"]
    assert common.ObjectParts(tmp_path / ".p.parts", other).load(3) is None
    assert common.ObjectParts(tmp_path / ".p.parts", {**settings, "seed": 6}).load(3) is None
    assert common.source_fingerprint("reassembly") == settings["code"]  # deterministic
    # Asked to, it takes another code's checkpoint (merging shards started before an unrelated edit).
    assert common.ObjectParts(tmp_path / ".p.parts", other, ("code",)).load(3) == ({"placed": 4}, None)


def test_exp4_pools_seeds_with_object_intervals(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--seeds 4,40`` on two of the six objects: both seeds' pieces are pooled, each seed's own figures
    are kept, and the intervals bracket the pooled means (objects resampled); bad seed lists are refused."""
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path))
    ex = _load("bench_exp4_partial")
    monkeypatch.setattr(ex, "CASES", ex.CASES[:2])
    assert ex.main(["--seeds", "4,40"]) == 0
    fig = json.loads((tmp_path / "exp4_partial_seeds4_40.json").read_text())["figures"]
    assert fig["seeds"] == [4, 40]
    for name in ("clean", "noisy_masks"):
        p = fig[name]
        s = p["summary"]
        assert set(p["per_seed"]) == {"4", "40"} and len(p["cases"]) == 4
        assert s["n_matches"] == sum(v["n_matches"] for v in p["per_seed"].values())
        lo, hi = s["iou_mean_ci95"]
        assert lo <= s["iou_mean"] <= hi and lo > 0.0
        lo, hi = s["chamfer_px_mean_ci95"]
        assert lo <= s["chamfer_px_mean"] <= hi
    with pytest.raises(SystemExit, match="--seeds"):
        ex.main(["--seeds", "9-3"])
    with pytest.raises(SystemExit, match="--quick"):
        ex.main(["--seeds", "4", "--quick"])
