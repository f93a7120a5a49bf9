"""Calibration from ball presses, JSON round trip, the shipped default and the CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.tactile_sim import MINI, LambertianParams, ratio_light_matrix
from reassembly.tactile import (
    Calibration,
    TactileInputError,
    calibrate_from_ball_presses,
    default_calibration,
)
from reassembly.tactile.calibrate import main as calibrate_main

BALL_RADIUS_MM = 3.0  # as in conftest.ball_presses


def test_recovers_light_matrix(ball_presses) -> None:
    frames, bg, truth = ball_presses
    cal = calibrate_from_ball_presses(frames, bg, BALL_RADIUS_MM, MINI.mm_per_px)
    assert np.abs(cal.light_matrix - truth).max() < 0.03
    assert cal.residual < 0.02  # mostly sensor noise: ~1.5 DN on a ~140 DN background
    assert cal.meta["frames"] == 6


def test_gain_fit_does_not_hurt(ball_presses) -> None:
    frames, bg, truth = ball_presses
    cal = calibrate_from_ball_presses(frames, bg, BALL_RADIUS_MM, MINI.mm_per_px, fit_gain=True)
    assert cal.gain_poly is not None
    assert np.abs(cal.light_matrix - truth).max() < 0.04


def test_json_round_trip(tmp_path: Path, ball_presses) -> None:
    frames, bg, _ = ball_presses
    cal = calibrate_from_ball_presses(frames[:2], bg, BALL_RADIUS_MM, MINI.mm_per_px, fit_gain=True)
    cal.save(tmp_path / "c.json")
    back = Calibration.load(tmp_path / "c.json")
    assert np.allclose(back.light_matrix, cal.light_matrix)
    assert np.allclose(back.gain_poly, cal.gain_poly)
    assert back.image_size == (320, 240)


def test_default_matches_simulator_nominal() -> None:
    cal = default_calibration()
    assert np.allclose(cal.light_matrix, ratio_light_matrix(LambertianParams()), atol=1e-5)
    assert cal.mm_per_px == MINI.mm_per_px


def test_cli_reports_residual(tmp_path: Path, ball_presses, capsys) -> None:
    frames, bg, _ = ball_presses
    (tmp_path / "frames").mkdir()
    for i, f in enumerate(frames[:3]):
        cv2.imwrite(str(tmp_path / "frames" / f"ball_{i}.png"), f[..., ::-1])
    cv2.imwrite(str(tmp_path / "bg.png"), bg[..., ::-1])
    rc = calibrate_main(
        [
            "--frames",
            str(tmp_path / "frames"),
            "--background",
            str(tmp_path / "bg.png"),
            "--radius-mm",
            str(BALL_RADIUS_MM),
            "--mm-per-px",
            str(MINI.mm_per_px),
            "--out",
            str(tmp_path / "calib.json"),
        ]
    )
    assert rc == 0
    assert "residual" in capsys.readouterr().out
    assert Calibration.load(tmp_path / "calib.json").meta["frames"] == 3


def test_bad_inputs(tmp_path: Path, ball_presses, capsys) -> None:
    frames, bg, _ = ball_presses
    with pytest.raises(TactileInputError, match=r"frames\[1\]: shape"):
        calibrate_from_ball_presses([frames[0], frames[1][:100]], bg, 3.0, MINI.mm_per_px)
    with pytest.raises(TactileInputError, match=r"frames\[0\]: ball press: no contact"):
        calibrate_from_ball_presses([bg], bg, 3.0, MINI.mm_per_px)
    with pytest.raises(TactileInputError, match="ball_radius_mm"):
        calibrate_from_ball_presses(frames, bg, -1.0, MINI.mm_per_px)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(TactileInputError, match="bad.json: not valid JSON"):
        Calibration.load(tmp_path / "bad.json")
    (tmp_path / "short.json").write_text('{"light_matrix": [[1, 0], [0, 1]], "mm_per_px": 0.06}')
    with pytest.raises(TactileInputError, match="short.json: Calibration.light_matrix"):
        Calibration.load(tmp_path / "short.json")
    rc = calibrate_main(
        [
            "--frames",
            str(tmp_path / "nowhere"),
            "--background",
            "x.png",
            "--radius-mm",
            "3",
            "--mm-per-px",
            "0.06",
            "--out",
            str(tmp_path / "o.json"),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nowhere" in err
