"""Rig commands.

    python -m hardware.cli run [hydra overrides...]            the figure-12 loop (rig=sim by default)
    python -m hardware.cli record-handeye JOINTS.json OUT/ [overrides...]   move + capture board views
    python -m hardware.cli calibrate-handeye VIEWS_DIR --calibration FILE [--board 9x6 --square 0.02]
    python -m hardware.cli check-handeye VIEWS_DIR --calibration FILE
    python -m hardware.cli calibrate-tactile PRESSES.json --side left --calibration FILE
    python -m hardware.cli selftest-handeye                    synthetic render -> detect -> solve -> check

VIEWS_DIR holds views.json: [{"image": "000.png", "base_T_flange": 4x4}, ...] (record-handeye writes it).
PRESSES.json: [{"pin_in_finger": [x, y, z], "frame": "f.png", "reference": "r.png"}, ...].
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from hardware.calibration.handeye import Board, board_pose, calibrate_hand_eye, check_hand_eye, detect_chessboard
from hardware.calibration.store import RigCalibration, load_calibration
from hardware.errors import RigConfigError, RigError


def _board(spec: str, square: float) -> Board:
    cols, _, rows = spec.partition("x")
    return Board(int(cols), int(rows), square)


def _load_views(views_dir: Path, board: Board) -> tuple[list[np.ndarray], list[np.ndarray], tuple[int, int]]:
    entries = json.loads((views_dir / "views.json").read_text())
    flanges, corners, size = [], [], None
    for e in entries:
        img = cv2.imread(str(views_dir / e["image"]), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise FileNotFoundError(f"views.json: cannot read {views_dir / e['image']}")
        size = (img.shape[1], img.shape[0])
        c = detect_chessboard(img, board)
        if c is None:
            print(f"  {e['image']}: board not found, skipped")
            continue
        flanges.append(np.asarray(e["base_T_flange"], dtype=np.float64))
        corners.append(c)
    return flanges, corners, size


def cmd_calibrate_handeye(a: argparse.Namespace) -> int:
    board = _board(a.board, a.square)
    flanges, corners, size = _load_views(Path(a.views), board)
    path = Path(a.calibration)
    cal = load_calibration(path) if path.exists() else None
    if a.intrinsics == "calibrate" or cal is None:
        from hardware.calibration.handeye import calibrate_intrinsics

        K, dist, rms = calibrate_intrinsics(corners, board, size)
        print(f"intrinsics: RMS {rms:.3f} px")
    else:
        K, dist = cal.K, cal.distortion
    X = calibrate_hand_eye(flanges, [board_pose(c, board, K, dist) for c in corners], a.method)
    check = check_hand_eye(X, flanges, corners, board, K, dist)
    cal = cal or RigCalibration(K=K, cam_in_flange=X)
    cal.K, cal.distortion, cal.image_size, cal.cam_in_flange = K, np.asarray(dist), size, X
    cal.checks["handeye"] = {**check.to_dict(), "method": a.method, "date": time.strftime("%Y-%m-%d %H:%M")}
    cal.save(path)
    print(f"hand-eye from {check.n_views} views: reprojection RMS {check.rms_px:.3f} px (max {check.max_px:.3f}), "
          f"board spread {check.board_spread_mm:.2f} mm -> {path}")
    return 0


def cmd_check_handeye(a: argparse.Namespace) -> int:
    board = _board(a.board, a.square)
    cal = load_calibration(a.calibration)
    flanges, corners, _ = _load_views(Path(a.views), board)
    check = check_hand_eye(cal.cam_in_flange, flanges, corners, board, cal.K, cal.distortion)
    print(json.dumps(check.to_dict(), indent=1))
    ok = check.rms_px <= a.max_rms_px
    print(f"reprojection RMS {check.rms_px:.3f} px: {'OK' if ok else 'FAILED'} (limit {a.max_rms_px} px)")
    return 0 if ok else 1


def cmd_calibrate_tactile(a: argparse.Namespace) -> int:
    from hardware.calibration.tactile_mount import calibrate_sensor_to_finger, contact_centroid_px

    presses = json.loads(Path(a.presses).read_text())
    root = Path(a.presses).parent
    cal = load_calibration(a.calibration)
    pins, contacts = [], []
    for p in presses:
        frame = cv2.cvtColor(cv2.imread(str(root / p["frame"])), cv2.COLOR_BGR2RGB)
        ref = cv2.cvtColor(cv2.imread(str(root / p["reference"])), cv2.COLOR_BGR2RGB)
        contacts.append(contact_centroid_px(frame, ref))
        pins.append(np.asarray(p["pin_in_finger"], dtype=np.float64))
    mount = cal.tactile[a.side]
    T, rms = calibrate_sensor_to_finger(pins, contacts, mount.mm_per_px, (frame.shape[1], frame.shape[0]))
    mount.sensor_to_finger = T
    cal.checks[f"tactile_{a.side}"] = {"rms_mm": rms, "n_presses": len(pins), "date": time.strftime("%Y-%m-%d %H:%M")}
    cal.save(a.calibration)
    print(f"sensor_to_finger ({a.side}) from {len(pins)} presses: RMS {rms:.3f} mm -> {a.calibration}")
    return 0


def cmd_record_handeye(a: argparse.Namespace) -> int:
    from hardware.config import load_rig_config
    from hardware.rig import build_rig
    from hardware.runtime import camera_in_base
    from hardware.transforms import invert, vector_to_pose

    cfg = load_rig_config(a.overrides)
    joints = json.loads(Path(a.joints).read_text())
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    views = []
    with build_rig(cfg) as rig:  # every move goes through the safety envelope
        for i, q in enumerate(joints):
            rig.arm.move_j(np.asarray(q), cfg.motion.joint_speed, cfg.motion.joint_accel)
            frame = rig.camera.capture()
            flange = camera_in_base(rig) @ invert(rig.calibration.cam_in_flange)
            if cfg.kind == "real":  # on the real rig read the flange pose directly, not via a calibration
                flange = rig.arm.tcp_pose() @ invert(vector_to_pose(cfg.arm.tcp_offset))
            name = f"{i:03d}.png"
            cv2.imwrite(str(out / name), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
            views.append({"image": name, "base_T_flange": flange.tolist()})
    (out / "views.json").write_text(json.dumps(views, indent=1))
    print(f"recorded {len(views)} views -> {out / 'views.json'}")
    return 0


def cmd_selftest_handeye(a: argparse.Namespace) -> int:
    from hardware.calibration.synthetic import render_board, synthetic_views
    from hardware.transforms import invert, pose_distance, vector_to_pose

    rng = np.random.default_rng(a.seed)
    board = Board(9, 6, 0.02)
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    X = vector_to_pose([0.01, 0.085, 0.03, 0.05, -0.03, 1.57])
    bTb = vector_to_pose([0.05, -0.5, 0.0, 0.0, 0.0, 0.3])
    flanges, corners = [], []
    for Tf in synthetic_views(rng, X, bTb, board, a.views):
        c = detect_chessboard(render_board(board, invert(Tf @ X) @ bTb, K, (640, 480), rng), board)
        if c is not None:
            flanges.append(Tf)
            corners.append(c)
    Xh = calibrate_hand_eye(flanges, [board_pose(c, board, K) for c in corners])
    dt, dr = pose_distance(X, Xh)
    check = check_hand_eye(Xh, flanges, corners, board, K)
    print(f"synthetic hand-eye: {len(corners)} views, error {dt * 1000:.3f} mm / {np.degrees(dr):.4f} deg, "
          f"reprojection RMS {check.rms_px:.3f} px")
    return 0 if dt < 1e-3 else 1


def cmd_run(a: argparse.Namespace) -> int:
    from hardware.config import load_rig_config
    from hardware.perception.onnx_models import OnnxClassifier, OnnxSegmenter
    from hardware.rig import build_rig
    from hardware.runtime import run

    cfg = load_rig_config(a.overrides)
    if not cfg.models.segmenter:
        raise RigConfigError("models.segmenter: missing (path to the exported model.onnx)")
    seg = OnnxSegmenter(cfg.models.segmenter)
    clf = OnnxClassifier(cfg.models.classifier) if cfg.models.classifier else None
    contact = None
    if cfg.models.contact_unet:
        from reassembly.tactile.learned_mask import OnnxContactSegmenter

        contact = OnnxContactSegmenter(cfg.models.contact_unet)
    summary = run(build_rig(cfg), seg, clf, contact=contact)
    print(json.dumps(summary, indent=1))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hardware.cli", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("overrides", nargs="*")
    r.set_defaults(fn=cmd_run)
    for name, fn in (("calibrate-handeye", cmd_calibrate_handeye), ("check-handeye", cmd_check_handeye)):
        c = sub.add_parser(name)
        c.add_argument("views")
        c.add_argument("--calibration", required=True)
        c.add_argument("--board", default="9x6", help="inner corners COLSxROWS")
        c.add_argument("--square", type=float, default=0.02, help="square size, metres")
        c.add_argument("--method", default="park")
        c.add_argument("--intrinsics", choices=("file", "calibrate"), default="file")
        c.add_argument("--max-rms-px", type=float, default=1.0)
        c.set_defaults(fn=fn)
    t = sub.add_parser("calibrate-tactile")
    t.add_argument("presses")
    t.add_argument("--side", choices=("left", "right"), required=True)
    t.add_argument("--calibration", required=True)
    t.set_defaults(fn=cmd_calibrate_tactile)
    h = sub.add_parser("record-handeye")
    h.add_argument("joints")
    h.add_argument("out")
    h.add_argument("overrides", nargs="*")
    h.set_defaults(fn=cmd_record_handeye)
    s = sub.add_parser("selftest-handeye")
    s.add_argument("--views", type=int, default=10)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(fn=cmd_selftest_handeye)
    a = p.parse_args(argv)
    try:
        return a.fn(a)
    except (RigError, RigConfigError, FileNotFoundError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
