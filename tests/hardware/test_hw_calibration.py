"""Hand-eye calibration recovers a known camera mount from rendered board views; the file round-trips."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.calibration.handeye import Board, board_pose, calibrate_hand_eye, check_hand_eye, detect_chessboard
from hardware.calibration.store import RigCalibration, load_calibration
from hardware.calibration.synthetic import render_board, synthetic_views
from hardware.calibration.tactile_mount import calibrate_sensor_to_finger, contact_centroid_px, kabsch
from hardware.errors import RigConfigError
from hardware.transforms import invert, pose_distance, vector_to_pose

K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
X_TRUE = vector_to_pose([0.012, 0.085, 0.031, 0.05, -0.03, 1.57])
BOARD = Board(9, 6, 0.02)


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(3)
    base_T_board = vector_to_pose([0.05, -0.5, 0.0, 0.0, 0.0, 0.3])
    flanges, corners = [], []
    for Tf in synthetic_views(rng, X_TRUE, base_T_board, BOARD, n_views=10):
        img = render_board(BOARD, invert(Tf @ X_TRUE) @ base_T_board, K, (640, 480), rng)
        c = detect_chessboard(img, BOARD)  # real detection on the rendered image
        if c is not None:
            flanges.append(Tf)
            corners.append(c)
    assert len(corners) >= 8
    return flanges, corners


def test_hand_eye_recovers_mount(views):
    flanges, corners = views
    X = calibrate_hand_eye(flanges, [board_pose(c, BOARD, K) for c in corners], method="park")
    dt, dr = pose_distance(X, X_TRUE)
    assert dt < 1e-3 and np.degrees(dr) < 0.1
    check = check_hand_eye(X, flanges, corners, BOARD, K)
    assert check.rms_px < 0.5 and check.n_views == len(corners)
    # A wrong mount (5 mm off) is caught by the check.
    bad = check_hand_eye(X @ vector_to_pose([0.005, 0, 0, 0, 0, 0]), flanges, corners, BOARD, K)
    assert bad.rms_px > 3 * check.rms_px and bad.board_spread_mm > 1.0


def test_needs_three_views(views):
    flanges, corners = views
    with pytest.raises(ValueError, match=">= 3 views"):
        calibrate_hand_eye(flanges[:2], [board_pose(c, BOARD, K) for c in corners[:2]])


def test_one_file_roundtrip_and_errors(tmp_path):
    cal = RigCalibration(K=K, cam_in_flange=X_TRUE, checks={"handeye": {"reprojection_rms_px": 0.1}})
    cal.tactile["left"].sensor_to_finger = vector_to_pose([0.001, 0, 0, 0, 0, 0.02])
    path = cal.save(tmp_path / "rig.yaml")
    back = load_calibration(path)
    np.testing.assert_allclose(back.cam_in_flange, X_TRUE)
    np.testing.assert_allclose(back.tactile["left"].sensor_to_finger, cal.tactile["left"].sensor_to_finger)
    assert back.checks["handeye"]["reprojection_rms_px"] == 0.1
    text = path.read_text().replace("format: transfrag-rig-calibration/1", "format: other")
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(RigConfigError, match="format"):
        load_calibration(tmp_path / "bad.yaml")
    with pytest.raises(RigConfigError, match="does not exist"):
        load_calibration(tmp_path / "missing.yaml")
    d = cal.to_dict()
    d["camera"]["cam_in_flange"][0][0] = 3.0
    import yaml

    (tmp_path / "skew.yaml").write_text(yaml.safe_dump(d))
    with pytest.raises(RigConfigError, match="camera.cam_in_flange: not a rigid"):
        load_calibration(tmp_path / "skew.yaml")


def test_sensor_to_finger_from_pin_presses(rng):
    T_true = vector_to_pose([0.002, -0.001, 0.0005, 0.01, -0.02, 0.03])
    mm = 0.0634
    px = rng.uniform([40, 30], [280, 210], (6, 2))
    sensor_m = np.c_[(px[:, 0] - 159.5) * mm, (px[:, 1] - 119.5) * mm, np.zeros(6)] * 1e-3
    pins = sensor_m @ T_true[:3, :3].T + T_true[:3, 3]
    T, rms = calibrate_sensor_to_finger(pins, [tuple(p) for p in px], mm)
    np.testing.assert_allclose(T, T_true, atol=1e-9)
    assert rms < 1e-6
    with pytest.raises(ValueError, match="collinear"):
        calibrate_sensor_to_finger(pins[:3], [(10, 10), (20, 20), (30, 30)], mm)
    ref = np.full((240, 320, 3), 100, np.uint8)
    frame = ref.copy()
    frame[100:110, 200:210] = 160
    assert contact_centroid_px(frame, ref) == pytest.approx((204.5, 104.5))
    np.testing.assert_allclose(kabsch(pins, pins), np.eye(4), atol=1e-12)


def test_cli_calibrate_then_check(tmp_path):
    import json

    import cv2

    from hardware.cli import main

    rng = np.random.default_rng(5)
    base_T_board = vector_to_pose([0.05, -0.5, 0.0, 0.0, 0.0, 0.3])
    views = []
    for i, Tf in enumerate(synthetic_views(rng, X_TRUE, base_T_board, BOARD, n_views=8)):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), render_board(BOARD, invert(Tf @ X_TRUE) @ base_T_board, K,
                                                                 (640, 480), rng))
        views.append({"image": f"{i:03d}.png", "base_T_flange": Tf.tolist()})
    (tmp_path / "views.json").write_text(json.dumps(views))
    cal_path = tmp_path / "rig_calibration.yaml"
    RigCalibration(K=K, cam_in_flange=np.eye(4)).save(cal_path)  # intrinsics known, mount not yet
    assert main(["calibrate-handeye", str(tmp_path), "--calibration", str(cal_path)]) == 0
    cal = load_calibration(cal_path)
    assert pose_distance(cal.cam_in_flange, X_TRUE)[0] < 1e-3
    assert cal.checks["handeye"]["reprojection_rms_px"] < 0.5
    assert main(["check-handeye", str(tmp_path), "--calibration", str(cal_path)]) == 0
    assert main(["check-handeye", str(tmp_path), "--calibration", str(tmp_path / "nope.yaml")]) == 2
