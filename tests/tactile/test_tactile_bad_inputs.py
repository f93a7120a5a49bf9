"""Bad input to the tactile CLIs and calibration files (issues 13 and 15): every case exits 2 with one
line naming the field or file, and leaves nothing on disk.

Each case is (name, how to break the input, CLI, words the message must contain).  The calibration file
cases start from the shipped default and change one field, as a user editing the JSON by hand would.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.tactile_sim import SimConfig, shapes, simulate_from_penetration
from reassembly.tactile import calibration as calibration_module
from reassembly.tactile.calibrate import main as calibrate_main
from reassembly.tactile.calibration import Calibration, default_calibration
from reassembly.tactile.reconstruct_cli import main as reconstruct_main

NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def press_pngs(tmp_path_factory) -> Path:
    """A simulated ball press, its background and a ball-press folder, as 8-bit PNGs."""
    root = tmp_path_factory.mktemp("press")
    s = simulate_from_penetration(shapes.sphere_cap(3.0, 0.7), np.random.default_rng(5), SimConfig())
    cv2.imwrite(str(root / "frame.png"), s.rgb[..., ::-1])
    cv2.imwrite(str(root / "bg.png"), s.background[..., ::-1])
    (root / "presses").mkdir()
    cv2.imwrite(str(root / "presses" / "ball_0.png"), s.rgb[..., ::-1])
    grey = cv2.cvtColor(s.rgb, cv2.COLOR_RGB2GRAY)
    cv2.imwrite(str(root / "grey.png"), grey)
    cv2.imwrite(str(root / "grey_rgb.png"), np.repeat(grey[..., None], 3, axis=-1))
    return root


def _calib(edit: Callable[[dict], None]) -> Callable[[Path], str]:
    def write(tmp: Path) -> str:
        d = default_calibration().to_dict()
        edit(d)
        path = tmp / "calib.json"
        # json writes NaN / Infinity, which Python's (and many) JSON readers accept: the load must refuse them.
        path.write_text(json.dumps(d))
        return str(path)

    return write


def _set(key: str, value: object) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d[key] = value

    return edit


def _poly(coef: object) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d["model"] = "poly"
        d["poly"] = {"degree": 1, "position_degree": 0, "scale": 1.0, "coef": coef}

    return edit


GOOD_POLY_COEF = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]

# (case id, calibration edit, words in the message)
CALIB_CASES = [
    ("gain_nan", _set("gain_poly", [[NAN, 0, 0, 0, 0, 0]] * 3), ["gain_poly", "NaN"]),
    ("gain_shape", _set("gain_poly", [[1, 0, 0]] * 3), ["gain_poly", "(3, 6)"]),
    ("gain_zero", _set("gain_poly", [[0, 0, 0, 0, 0, 0]] * 3), ["gain_poly", "zero"]),
    ("mm_per_px_inf", _set("mm_per_px", INF), ["mm_per_px"]),
    ("mm_per_px_negative", _set("mm_per_px", -0.06), ["mm_per_px"]),
    ("mm_per_px_text", _set("mm_per_px", "0.06"), ["mm_per_px"]),
    ("light_all_zero", _set("light_matrix", [[0, 0, 0]] * 3), ["light_matrix", "zero"]),
    ("light_nan", _set("light_matrix", [[NAN, 0, 0], [0, 1, 0], [0, 0, 1]]), ["light_matrix"]),
    ("light_singular", _set("light_matrix", [[1, 0, 0], [1, 0, 0], [0, 0, 1]]), ["light_matrix", "singular"]),
    ("light_shape", _set("light_matrix", [[1, 0], [0, 1]]), ["light_matrix", "(3, 3)"]),
    ("image_size_bad", _set("image_size", [320, -240]), ["image_size"]),
    ("model_unknown", _set("model", "mlp"), ["model"]),
    ("poly_missing", _set("model", "poly"), ["poly"]),
    ("poly_coef_nan", _poly([[NAN, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]), ["poly.coef", "NaN"]),
    ("poly_coef_shape", _poly(GOOD_POLY_COEF[:3]), ["poly.coef", "shape"]),
    ("contact_level", _set("contact_level", 1.5), ["contact_level"]),
    ("residual_nan", _set("residual", NAN), ["residual"]),
    ("missing_light", lambda d: d.pop("light_matrix"), ["light_matrix"]),
]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("case", CALIB_CASES, ids=[c[0] for c in CALIB_CASES])
def test_reconstruct_refuses_bad_calibration(case, press_pngs: Path, tmp_path: Path, capsys) -> None:
    _, edit, words = case
    calib = _calib(edit)(tmp_path)
    out = tmp_path / "out"
    rc = reconstruct_main([str(press_pngs / "frame.png"), "--background", str(press_pngs / "bg.png"),
                           "--calib", calib, "--out", str(out)])
    assert rc == 2
    err = _one_line_error(capsys)
    assert "calib.json" in err
    for w in words:
        assert w in err, err
    assert not out.exists()


@pytest.mark.parametrize("case", CALIB_CASES, ids=[c[0] for c in CALIB_CASES])
def test_load_raises_documented_exception(case, tmp_path: Path) -> None:
    from reassembly.tactile import TactileInputError

    calib = _calib(case[1])(tmp_path)
    with pytest.raises(TactileInputError, match="calib.json"):
        Calibration.load(calib)


def _calibrate_args(press: Path, tmp: Path, **over: str) -> list[str]:
    opts = {"--frames": str(press / "presses"), "--background": str(press / "bg.png"), "--radius-mm": "3",
            "--mm-per-px": "0.0634", "--out": str(tmp / "calib.json")}
    opts.update(over)
    argv = []
    for k, v in opts.items():
        argv += [k] if v == "" else [k, v]
    return argv


def _circles(tmp: Path, value: object) -> str:
    (tmp / "circles.json").write_text(json.dumps({"ball_0.png": value}))
    return str(tmp / "circles.json")


# (case id, options over the good ones (a callable gets tmp), words in the message)
CALIBRATE_CASES = [
    ("out_missing_parent", {"--out": lambda t: str(t / "no" / "such" / "calib.json")}, ["--out", "does not exist"]),
    ("out_is_folder", {"--out": lambda t: str(t)}, ["--out", "folder"]),
    ("mm_per_px_inf", {"--mm-per-px": "inf"}, ["--mm-per-px"]),
    ("mm_per_px_nan", {"--mm-per-px": "nan"}, ["--mm-per-px"]),
    ("radius_zero", {"--radius-mm": "0"}, ["--radius-mm"]),
    ("inner_fraction", {"--inner-fraction": "1.5"}, ["--inner-fraction"]),
    ("degree", {"--degree": "9"}, ["--degree"]),
    ("gain_with_poly", {"--fit-gain": ""}, ["--fit-gain"]),
    ("circles_nan", {"--circles": lambda t: _circles(t, [10, NAN, 5])}, ["circles", "ball_0.png"]),
    ("circles_missing_entry", {"--circles": lambda t: _circles(t, None)}, ["circles", "ball_0.png"]),
    ("circles_not_json", {"--circles": lambda t: str(t / "nope.json")}, ["circles", "nope.json"]),
    ("frames_missing", {"--frames": lambda t: str(t / "nowhere")}, ["nowhere"]),
    ("background_grey", {"--background": "GREY"}, ["grey.png", "grey-level"]),
]


@pytest.mark.parametrize("case", CALIBRATE_CASES, ids=[c[0] for c in CALIBRATE_CASES])
def test_calibrate_refuses_before_fitting(case, press_pngs: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    _, over, words = case
    fitted = []
    real = calibration_module.calibrate_from_ball_presses

    def spy(*a, **k):
        fitted.append(1)
        return real(*a, **k)

    monkeypatch.setattr("reassembly.tactile.calibrate.calibrate_from_ball_presses", spy)
    opts = {k: (v(tmp_path) if callable(v) else v) for k, v in over.items()}
    if opts.get("--background") == "GREY":
        opts["--background"] = str(press_pngs / "grey.png")
    before = set(tmp_path.rglob("*"))
    rc = calibrate_main(_calibrate_args(press_pngs, tmp_path, **opts))
    assert rc == 2
    err = _one_line_error(capsys)
    for w in words:
        assert w in err, err
    assert not fitted, "options must be checked before the (slow) fit"
    assert not (tmp_path / "calib.json").exists()
    assert {p for p in tmp_path.rglob("*") if p.name != "circles.json"} <= before | {tmp_path / "circles.json"}


@pytest.mark.parametrize("name", ["grey.png", "grey_rgb.png"])
def test_grey_level_frame_is_a_clear_error(name: str, press_pngs: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    rc = reconstruct_main([str(press_pngs / name), "--background", str(press_pngs / "bg.png"), "--out", str(out)])
    assert rc == 2
    err = _one_line_error(capsys)
    assert name in err and "grey-level" in err
    assert not out.exists()


def test_unknown_shipped_calibration_name(press_pngs: Path, tmp_path: Path, capsys) -> None:
    rc = reconstruct_main([str(press_pngs / "frame.png"), "--background", str(press_pngs / "bg.png"),
                           "--calib", "no_such_sensor", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "no_such_sensor" in _one_line_error(capsys)


@pytest.mark.parametrize("where", ["file", "under_file"])
def test_reconstruct_out_not_a_folder(where: str, press_pngs: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "plain.txt").write_text("x")
    out = tmp_path / "plain.txt" if where == "file" else tmp_path / "plain.txt" / "sub"
    rc = reconstruct_main([str(press_pngs / "frame.png"), "--background", str(press_pngs / "bg.png"),
                           "--out", str(out)])
    assert rc == 2
    assert "--out" in _one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt"]
