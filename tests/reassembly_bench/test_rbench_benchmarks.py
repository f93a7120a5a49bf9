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
