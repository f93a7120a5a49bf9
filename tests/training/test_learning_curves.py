"""benchmarks/learning_curves.py: curves read from Lightning CSV logs, summarised, drawn; bad runs refused."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import learning_curves as lc  # noqa: E402


def _log(folder: Path, rows: list[tuple[float, float]], extra_rows: int = 2) -> Path:
    """A Lightning-like CSV: train rows without val metrics, val rows with time/wall_min and val/iou."""
    (folder / "csv").mkdir(parents=True)
    lines = ["epoch,step,train/loss_step,time/wall_min,val/iou"]
    lines += [f"0,{k},0.9,," for k in range(extra_rows)]
    lines += [f"{k},{10 * k},,{t},{v}" for k, (t, v) in enumerate(rows)]
    (folder / "csv" / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_two_runs_are_read_summarised_and_drawn(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    a = _log(tmp_path / "a", [(1.0, 0.1), (12.0, 0.4), (35.0, 0.55), (31.0, 0.6)])  # out of order on purpose
    b = _log(tmp_path / "b", [(2.0, 0.05), (20.0, 0.3)])
    out = tmp_path / "res"
    assert lc.main(["--run", f"fast={a}", "--run", f"slow={b / 'csv' / 'metrics.csv'}", "--name", "lc",
                    "--out", str(out)]) == 0
    fig = json.loads((out / "lc.json").read_text())["figures"]
    fa, fb = fig["runs"]["fast"], fig["runs"]["slow"]
    assert fa["points"] == [[1.0, 0.1], [12.0, 0.4], [31.0, 0.6], [35.0, 0.55]]  # time order, train rows skipped
    assert fa["best"] == 0.6 and fa["best_at_min"] == 31.0 and fa["last"] == 0.55 and fa["best_by_30_min"] == 0.4
    assert fb["n_points"] == 2 and fb["best"] == 0.3 and "best_by_30_min" not in fb  # the run never got there
    img = cv2.imread(str(out / "lc.png"))
    assert img is not None and img.shape[:2] == (520, 900)
    assert "fast: 4 points, best 0.600 at 31.0 min" in capsys.readouterr().out


def test_bad_runs_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    a = _log(tmp_path / "a", [(1.0, 0.1)])
    assert lc.main(["--out", str(tmp_path)]) != 0
    assert lc.main(["--run", str(a), "--out", str(tmp_path)]) != 0  # no NAME=
    assert lc.main(["--run", f"x={tmp_path / 'missing'}", "--out", str(tmp_path)]) != 0
    assert lc.main(["--run", f"x={a}", "--metric", "val/dice", "--out", str(tmp_path)]) != 0
    assert lc.main(["--run", f"x={a}", "--run", f"x={a}", "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and "val/dice" in err[3] and "given twice" in err[4]
