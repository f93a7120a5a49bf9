"""benchmarks/diag_exp5_pair_features.py: feature AUCs from screen rows, on constructed rows."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def _row(total: float, face: float | None, contact: float, shared: float, mate: bool) -> dict:
    terms = {"total": total, "edge": 0.5, "gradient": 0.5, "height": 0.5, "face": face}
    row = {"shared_mm": shared, "coverage": 0.5, "contact_mm": contact}
    return {**row, "terms": terms, "accepted": total > 0} if mate else {**row, **terms}


def _screen_file(tmp_path: Path, rng: np.random.Generator) -> Path:
    # Mates: high face, long contact; strangers: low face, contact as long; near-mates: high face, short.
    pairs = [_row(0.6 + 0.1 * rng.random(), 0.8, 40 + 10 * rng.random(), 30.0, True) for _ in range(20)]
    false = ([_row(0.3 + 0.4 * rng.random(), 0.2, 40 + 10 * rng.random(), 0.0, False) for _ in range(20)]
             + [_row(0.7, 0.85, 5.0, 6.0, False) for _ in range(5)])
    rows = {"obj": {"pairs": pairs, "false_pair_terms": false, "n_fragments": 5, "placed": 1.0}}
    figures = {"variants": {"base": {m: {"rows": rows} for m in ("clean", "noisy")}}}
    path = tmp_path / "screen.json"
    path.write_text(json.dumps({"figures": figures}))
    return path


def test_face_separates_strangers_and_the_contact_share_the_near_mates(bench_module, tmp_path, monkeypatch):
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path / "results"))
    diag = bench_module("diag_exp5_pair_features")
    X, y, shared = diag.load_rows([_screen_file(tmp_path, np.random.default_rng(0))], "base", "clean")
    s = diag.summarise(X, y, shared, (5.0, 20.0))
    assert s["n_mates"] == 20 and s["n_false"] == 25 and s["n_strangers"] == 20
    assert s["features"]["face"]["vs_strangers"] == 1.0
    # The near-mates' faces agree as well as the mates' do: face alone cannot rank them below.
    assert s["features"]["face"]["vs_every_other_pair"] < 0.95
    # Their short contact does, once the score is scaled by it (negative control: a 5 mm reference does not).
    assert s["total_times_contact_share"]["20_mm"]["vs_every_other_pair"] > \
        s["total_times_contact_share"]["5_mm"]["vs_every_other_pair"]
    assert s["logistic_in_sample_ceiling"]["vs_every_other_pair"] >= 0.99


def test_rows_from_older_code_or_without_rows_name_the_file(bench_module, tmp_path):
    diag = bench_module("diag_exp5_pair_features")
    bad = tmp_path / "old.json"
    bad.write_text(json.dumps({"figures": {"variants": {"base": {"clean": {}}}}}))
    with pytest.raises(SystemExit, match="old.json"):
        diag.load_rows([bad], "base", "clean")
