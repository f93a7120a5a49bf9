"""Bad input to the hardware CLI and rig config, as a new user would type it (issue 15).

Every case must give exit code 2, exactly one line on stderr (``error: ...``) that names the
field or file at fault, and leave nothing behind on disk (no run folder, no half-recorded views,
no calibration file)."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from hardware.calibration.store import RigCalibration
from hardware.cli import main

K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, toy_dataset: Path, toy_segmenter: Path) -> dict[str, Path]:
    """Inputs shared by the cases, outside each case's own folder (which must stay unchanged)."""
    from hardware.perception.toy_models import constant_classifier

    d = tmp_path_factory.mktemp("inputs")
    (d / "random.onnx").write_bytes(np.random.default_rng(0).bytes(4096))
    constant_classifier(d / "classifier.onnx")
    cal = RigCalibration(K=K, cam_in_flange=np.eye(4))
    cal.save(d / "cal.yaml")
    for name, edit in (("cal_nan_K", lambda c: c["camera"]["K"][0].__setitem__(0, float("nan"))),
                       ("cal_inf_mm", lambda c: c["tactile"]["left"].__setitem__("mm_per_px", float("inf")))):
        c = cal.to_dict()
        edit(c)
        (d / f"{name}.yaml").write_text(yaml.safe_dump(c))
    (d / "cal_garbage.yaml").write_bytes(b"format: [unclosed\n\x00\xff")
    img = np.full((48, 64), 128, np.uint8)
    for name, views in (("views_bad_matrix", [{"image": "a.png", "base_T_flange": [[1, 0], [0, 1]]}]),
                        ("views_missing_image", [{"image": "nope.png", "base_T_flange": np.eye(4).tolist()}]),
                        ("views_no_board", [{"image": "a.png", "base_T_flange": np.eye(4).tolist()}] * 3)):
        (d / name).mkdir()
        cv2.imwrite(str(d / name / "a.png"), img)
        (d / name / "views.json").write_text(json.dumps(views))
    (d / "views_not_json").mkdir()
    (d / "views_not_json" / "views.json").write_text("[{'image': 'a.png',")
    (d / "presses_two.json").write_text(json.dumps([{"pin_in_finger": [0, 0, 0], "frame": "f.png",
                                                      "reference": "r.png"}] * 2))
    (d / "presses_bad_pin.json").write_text(json.dumps([{"pin_in_finger": [0, 0], "frame": "f.png",
                                                          "reference": "r.png"}] * 3))
    (d / "joints_short.json").write_text(json.dumps([[0, -1.5, 1.5, -1.5, -1.5, 0], [0, -1.5, 1.5, -1.5, -1.5],
                                                     [0, -1.5, 1.5, -1.5, -1.5, 0]]))
    (d / "joints_ok.json").write_text(json.dumps([[0, -1.5, 1.5, -1.5, -1.5, 0]] * 3))
    return {"ds": toy_dataset, "seg": toy_segmenter, "dir": d}


def _run(case_dir: Path, f: dict[str, Path], *extra: str) -> list[str]:
    return ["run", f"rig.sim.dataset={f['ds']}", f"run.out_dir={case_dir / 'run'}", *extra]


def _seg(f: dict[str, Path]) -> str:
    return f"models.segmenter={f['seg']}"


# (id, argv builder (case folder, files) -> argv, text the one-line message must contain)
CASES = [
    ("random_onnx_segmenter", lambda c, f: _run(c, f, f"models.segmenter={f['dir'] / 'random.onnx'}"),
     "models.segmenter: {dir}/random.onnx is not a loadable ONNX model"),
    ("classifier_as_segmenter", lambda c, f: _run(c, f, f"models.segmenter={f['dir'] / 'classifier.onnx'}"),
     "models.segmenter: {dir}/classifier.onnx"),
    ("missing_segmenter", lambda c, f: _run(c, f, f"models.segmenter={c / 'none.onnx'}"),
     "models.segmenter: {case}/none.onnx does not exist"),
    ("random_onnx_classifier", lambda c, f: _run(c, f, _seg(f), f"models.classifier={f['dir'] / 'random.onnx'}"),
     "models.classifier: {dir}/random.onnx"),
    ("random_onnx_contact_unet", lambda c, f: _run(c, f, _seg(f), f"models.contact_unet={f['dir'] / 'random.onnx'}"),
     "models.contact_unet:"),
    ("linear_speed_inf", lambda c, f: _run(c, f, _seg(f), "safety.max_linear_speed=inf"), "safety.max_linear_speed:"),
    ("tilt_nan", lambda c, f: _run(c, f, _seg(f), "safety.max_tool_tilt_deg=nan"), "safety.max_tool_tilt_deg:"),
    ("joint_speed_absurd", lambda c, f: _run(c, f, _seg(f), "safety.max_joint_speed=100"), "safety.max_joint_speed:"),
    ("joint_accel_negative", lambda c, f: _run(c, f, _seg(f), "safety.max_joint_accel=-1"), "safety.max_joint_accel:"),
    ("path_tilt_below_tool_tilt", lambda c, f: _run(c, f, _seg(f), "safety.max_path_tilt_deg=10"),
     "safety.max_path_tilt_deg: 10.0 below safety.max_tool_tilt_deg"),
    ("path_tolerance_zero", lambda c, f: _run(c, f, _seg(f), "safety.path_tolerance=0"), "safety.path_tolerance:"),
    ("workspace_inf", lambda c, f: _run(c, f, _seg(f), "safety.workspace_max=[0.45,-0.15,inf]"),
     "safety.workspace_max:"),
    ("arm_box_inverted", lambda c, f: _run(c, f, _seg(f), "safety.arm_min=[-1,-1,1.5]"), "safety.arm_min[2]:"),
    ("joint_limit_nan", lambda c, f: _run(c, f, _seg(f), "safety.joint_max=[6,0,3,6,6,nan]"), "safety.joint_max:"),
    ("gripper_force_nan", lambda c, f: _run(c, f, _seg(f), "safety.max_gripper_force=nan"),
     "safety.max_gripper_force:"),
    ("misspelt_limit", lambda c, f: _run(c, f, _seg(f), "+safety.max_linear_sped=0.1"),
     "safety.max_linear_sped: unknown key"),
    ("approach_height_inf", lambda c, f: _run(c, f, _seg(f), "motion.approach_height=inf"), "motion.approach_height:"),
    ("closing_axis_zero", lambda c, f: _run(c, f, _seg(f), "gripper_geometry.closing_axis=[0,0,0]"),
     "gripper_geometry.closing_axis:"),
    ("stroke_negative", lambda c, f: _run(c, f, _seg(f), "gripper_geometry.stroke_m=-1"), "gripper_geometry.stroke_m:"),
    ("seed_negative", lambda c, f: _run(c, f, _seg(f), "run.seed=-1"), "run.seed:"),
    ("observe_outside_joint_limits", lambda c, f: _run(c, f, _seg(f), "rig.arm.observe_joints=[0,0.5,0,0,0,0]"),
     "rig.arm.observe_joints[1]:"),
    ("tcp_offset_absurd", lambda c, f: _run(c, f, _seg(f), "rig.arm.tcp_offset=[0,0,5,0,0,0]"), "rig.arm.tcp_offset:"),
    ("database_folder_missing", lambda c, f: _run(c, f, _seg(f), f"database={c / 'no' / 'db.sqlite'}"),
     "database: the folder {case}/no"),
    ("calibration_missing", lambda c, f: _run(c, f, _seg(f), f"rig.calibration={c / 'cal.yaml'}"),
     "rig.calibration: {case}/cal.yaml does not exist"),
    ("calibration_nan_K", lambda c, f: _run(c, f, _seg(f), f"rig.calibration={f['dir'] / 'cal_nan_K.yaml'}"),
     "{dir}/cal_nan_K.yaml: camera.K: holds non-finite values"),
    ("workspace_below_table", lambda c, f: _run(c, f, _seg(f), "safety.workspace_min=[-0.45,-0.75,-0.5]"),
     "safety.workspace_min[2]: -0.5 is below the table top"),
    ("out_dir_under_a_file", lambda c, f: _run(c, f, _seg(f), f"run.out_dir={f['dir'] / 'random.onnx' / 'run'}"),
     "run.out_dir: cannot write"),
    ("calibration_output_under_a_file", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_no_board"),
                                                      "--calibration", str(f["dir"] / "random.onnx" / "cal.yaml")],
     "--calibration: cannot write {dir}/random.onnx/cal.yaml"),
    ("board_one_number", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                       str(c / "cal.yaml"), "--board", "9"], "--board:"),
    ("square_nan", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                 str(c / "cal.yaml"), "--square", "nan"], "--square:"),
    ("method_unknown", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                     str(c / "cal.yaml"), "--method", "nope"], "--method"),
    ("views_bad_matrix", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_bad_matrix"), "--calibration",
                                       str(c / "cal.yaml")], "views.json[0].base_T_flange:"),
    ("views_missing_image", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_missing_image"),
                                          "--calibration", str(c / "cal.yaml")], "nope.png"),
    ("views_not_json", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_not_json"), "--calibration",
                                     str(c / "cal.yaml")], "views.json: {dir}/views_not_json/views.json"),
    ("views_no_board_found", lambda c, f: ["calibrate-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                           str(c / "cal.yaml")], "board was found in 0 of 3 views"),
    ("views_dir_missing", lambda c, f: ["check-handeye", str(c / "nodir"), "--calibration",
                                        str(f["dir"] / "cal.yaml")], "{case}/nodir/views.json"),
    ("calibration_garbage", lambda c, f: ["check-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                          str(f["dir"] / "cal_garbage.yaml")], "{dir}/cal_garbage.yaml"),
    ("max_rms_nan", lambda c, f: ["check-handeye", str(f["dir"] / "views_no_board"), "--calibration",
                                  str(f["dir"] / "cal.yaml"), "--max-rms-px", "nan"], "--max-rms-px"),
    ("presses_too_few", lambda c, f: ["calibrate-tactile", str(f["dir"] / "presses_two.json"), "--side", "left",
                                      "--calibration", str(f["dir"] / "cal.yaml")], "presses: {dir}/presses_two.json"),
    ("presses_bad_pin", lambda c, f: ["calibrate-tactile", str(f["dir"] / "presses_bad_pin.json"), "--side", "left",
                                      "--calibration", str(f["dir"] / "cal.yaml")], "presses[0].pin_in_finger:"),
    ("tactile_mm_per_px_inf", lambda c, f: ["calibrate-tactile", str(f["dir"] / "presses_two.json"), "--side", "left",
                                            "--calibration", str(f["dir"] / "cal_inf_mm.yaml")],
     "tactile.left.mm_per_px:"),
    ("record_short_joint_vector", lambda c, f: ["record-handeye", str(f["dir"] / "joints_short.json"), str(c / "rec"),
                                                f"rig.sim.dataset={f['ds']}"], "joints[1]:"),
    ("record_into_full_folder", lambda c, f: ["record-handeye", str(f["dir"] / "joints_ok.json"),
                                              str(f["dir"]), f"rig.sim.dataset={f['ds']}"],
     "out: {dir} exists and is not an empty folder"),
    ("selftest_no_views", lambda c, f: ["selftest-handeye", "--views", "0"], "--views"),
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse usage errors
        rc = e.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("name,argv,expect", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(name, argv, expect, files, tmp_path, capsys):
    case = tmp_path / "case"
    case.mkdir()
    before_inputs = _tree(files["dir"])
    rc, err = _call(argv(case, files), capsys)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert expect.format(dir=files["dir"], case=case) in lines[0], lines[0]
    assert _tree(case) == set(), _tree(case)  # no run folder, no recording, no calibration
    assert _tree(files["dir"]) == before_inputs


def test_refused_move_while_recording_leaves_no_half_recording(files, tmp_path, capsys):
    """record-handeye moves through the safety layer: a refused sweep stops it with one line, and
    the views recorded before it are not left behind as a half-finished folder."""
    from hardware.config import load_rig_config
    from hardware.rig import build_rig

    with build_rig(load_rig_config([f"rig.sim.dataset={files['ds']}"])) as rig:
        q = rig.observe_joints
    swept = q.copy()
    swept[0] += -2 * np.pi if q[0] > 0 else 2 * np.pi  # the same pose, the base turned a full circle
    joints = tmp_path / "joints.json"
    joints.write_text(json.dumps([q.tolist(), q.tolist(), swept.tolist()]))
    out = tmp_path / "rec"
    rc, err = _call(["record-handeye", str(joints), str(out), f"rig.sim.dataset={files['ds']}"], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "arm: refused move_j" in lines[0], err
    assert _tree(tmp_path) == {"joints.json"}
    # the same recording without the sweep works and writes the folder in one piece
    joints.write_text(json.dumps([q.tolist()] * 3))
    rc, err = _call(["record-handeye", str(joints), str(out), f"rig.sim.dataset={files['ds']}"], capsys)
    assert rc == 0, err
    assert _tree(out) == {"000.png", "001.png", "002.png", "views.json"}
