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
from typing import Any

import cv2
import numpy as np

from core.cli import ArgumentParser, report
from hardware.calibration.handeye import Board, board_pose, calibrate_hand_eye, check_hand_eye, detect_chessboard
from hardware.calibration.store import RigCalibration, load_calibration
from hardware.errors import RigConfigError, RigError


def _board(spec: str, square: float) -> Board:
    cols, x, rows = spec.lower().partition("x")
    if not (x and cols.strip().isdigit() and rows.strip().isdigit() and int(cols) >= 2 and int(rows) >= 2):
        raise RigConfigError(f"--board: expected COLSxROWS inner corners (each >= 2), e.g. 9x6, got {spec!r}")
    if not (np.isfinite(square) and 0.0 < square <= 0.5):
        raise RigConfigError(f"--square: the square size must be finite, 0 < s <= 0.5 m, got {square}")
    return Board(int(cols), int(rows), square)


def _check_output(path: Path, what: str) -> None:
    """Before any work: the folder ``path`` goes into must exist (or be creatable) and be a folder,
    so that a fit or a recording is not lost at the end for want of a place to write it."""
    anc = path.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise NotADirectoryError(f"{what}: cannot write {path}: {anc} is not a folder")


def _read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise FileNotFoundError(f"{what}: {path} does not exist")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RigConfigError(f"{what}: {path} is not valid JSON ({str(e).splitlines()[0]})") from None


def _read_image(path: Path, what: str, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    # Checked before cv2.imread: OpenCV prints its own warning line for a missing file.
    if not path.is_file():
        raise FileNotFoundError(f"{what}: cannot read {path} (no such file)")
    img = cv2.imread(str(path), flags)
    if img is None:
        raise RigConfigError(f"{what}: cannot read {path} (not an image OpenCV can decode)")
    return img


def _matrix4(v: Any, where: str) -> np.ndarray:
    from hardware.transforms import is_rigid

    try:
        m = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (4, 4) or not np.isfinite(m).all() or not is_rigid(m, 1e-4):
        raise RigConfigError(f"{where}: expected a finite rigid 4x4 transform, got {str(v)[:80]}")
    return m


def _load_views(views_dir: Path, board: Board) -> tuple[list[np.ndarray], list[np.ndarray], tuple[int, int]]:
    entries = _read_json(views_dir / "views.json", "views.json")
    if not isinstance(entries, list) or not entries:
        raise RigConfigError(f"views.json: {views_dir / 'views.json'}: expected a non-empty list of "
                             '{"image": ..., "base_T_flange": 4x4} entries')
    flanges, corners, size = [], [], None
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("image"), str) or "base_T_flange" not in e:
            raise RigConfigError(f"views.json[{i}]: expected an image name and a base_T_flange 4x4, got {str(e)[:80]}")
        flange = _matrix4(e["base_T_flange"], f"views.json[{i}].base_T_flange")
        img = _read_image(views_dir / e["image"], f"views.json[{i}].image", cv2.IMREAD_GRAYSCALE)
        if size is not None and (img.shape[1], img.shape[0]) != size:
            raise RigConfigError(f"views.json[{i}].image: {img.shape[1]}x{img.shape[0]} px, the first view is "
                                 f"{size[0]}x{size[1]}")
        size = (img.shape[1], img.shape[0])
        c = detect_chessboard(img, board)
        if c is None:
            print(f"  {e['image']}: board not found, skipped")
            continue
        flanges.append(flange)
        corners.append(c)
    if len(corners) < 3:
        raise RigConfigError(f"views.json: the {board.cols}x{board.rows} board was found in {len(corners)} of "
                             f"{len(entries)} views; hand-eye needs >= 3 (check --board)")
    return flanges, corners, size


def cmd_calibrate_handeye(a: argparse.Namespace) -> int:
    board = _board(a.board, a.square)
    path = Path(a.calibration)
    _check_output(path, "--calibration")
    flanges, corners, size = _load_views(Path(a.views), board)
    cal = load_calibration(path) if path.exists() else None
    if a.intrinsics == "calibrate" or cal is None:
        from hardware.calibration.handeye import calibrate_intrinsics

        K, dist, rms = calibrate_intrinsics(corners, board, size)
        print(f"intrinsics: RMS {rms:.3f} px")
    else:
        K, dist = cal.K, cal.distortion
    try:
        X = calibrate_hand_eye(flanges, [board_pose(c, board, K, dist) for c in corners], a.method)
    except ValueError as e:  # degenerate views (all poses alike), PnP failure
        raise RigConfigError(f"views.json: {e}") from None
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

    presses = _read_json(Path(a.presses), "presses")
    root = Path(a.presses).parent
    cal = load_calibration(a.calibration)
    if not isinstance(presses, list) or len(presses) < 3:
        raise RigConfigError(f"presses: {a.presses}: expected a list of >= 3 "
                             '{"pin_in_finger": [x, y, z], "frame": ..., "reference": ...} entries')
    pins, contacts = [], []
    for i, p in enumerate(presses):
        if not isinstance(p, dict) or not all(isinstance(p.get(k), str) for k in ("frame", "reference")):
            raise RigConfigError(f"presses[{i}]: expected frame and reference image names, got {str(p)[:80]}")
        try:
            pin = np.asarray(p.get("pin_in_finger"), dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            pin = np.zeros(0)
        if pin.shape != (3,) or not np.isfinite(pin).all():
            raise RigConfigError(f"presses[{i}].pin_in_finger: expected 3 finite numbers (m), got "
                                 f"{p.get('pin_in_finger')!r}")
        frame = cv2.cvtColor(_read_image(root / p["frame"], f"presses[{i}].frame"), cv2.COLOR_BGR2RGB)
        ref = cv2.cvtColor(_read_image(root / p["reference"], f"presses[{i}].reference"), cv2.COLOR_BGR2RGB)
        if frame.shape != ref.shape:
            raise RigConfigError(f"presses[{i}]: frame {frame.shape[1]}x{frame.shape[0]} and reference "
                                 f"{ref.shape[1]}x{ref.shape[0]} differ in size")
        try:
            contacts.append(contact_centroid_px(frame, ref))
        except ValueError as e:
            raise RigConfigError(f"presses[{i}].frame: {root / p['frame']}: {e}") from None
        pins.append(pin)
    mount = cal.tactile[a.side]
    try:
        T, rms = calibrate_sensor_to_finger(pins, contacts, mount.mm_per_px, (frame.shape[1], frame.shape[0]))
    except ValueError as e:
        raise RigConfigError(f"presses: {e}") from None
    mount.sensor_to_finger = T
    cal.checks[f"tactile_{a.side}"] = {"rms_mm": rms, "n_presses": len(pins), "date": time.strftime("%Y-%m-%d %H:%M")}
    cal.save(a.calibration)
    print(f"sensor_to_finger ({a.side}) from {len(pins)} presses: RMS {rms:.3f} mm -> {a.calibration}")
    return 0


def cmd_record_handeye(a: argparse.Namespace) -> int:
    import shutil
    import tempfile

    from hardware.config import load_rig_config
    from hardware.rig import build_rig
    from hardware.runtime import camera_in_base
    from hardware.transforms import invert, vector_to_pose

    cfg = load_rig_config(a.overrides)
    joints = _read_json(Path(a.joints), "joints")
    if not isinstance(joints, list) or len(joints) < 3:
        raise RigConfigError(f"joints: {a.joints}: expected a list of >= 3 joint vectors (6 rad each)")
    for i, q in enumerate(joints):
        try:
            ok = np.asarray(q, dtype=np.float64).shape == (6,) and bool(np.isfinite(np.asarray(q, float)).all())
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise RigConfigError(f"joints[{i}]: expected 6 finite numbers (rad), got {str(q)[:80]}")
    out = Path(a.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"out: {out} exists and is not an empty folder")
    _check_output(out, "out")
    # Record into a temporary folder beside the output and rename it at the end: a refused move
    # or a lost sensor half way leaves no half-recorded views.json behind.
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        views = []
        with build_rig(cfg) as rig:  # every move goes through the safety envelope
            for i, q in enumerate(joints):
                rig.arm.move_j(np.asarray(q, dtype=np.float64), cfg.motion.joint_speed, cfg.motion.joint_accel)
                frame = rig.camera.capture()
                flange = camera_in_base(rig) @ invert(rig.calibration.cam_in_flange)
                if cfg.kind == "real":  # on the real rig read the flange pose directly, not via a calibration
                    flange = rig.arm.tcp_pose() @ invert(vector_to_pose(cfg.arm.tcp_offset))
                name = f"{i:03d}.png"
                if not cv2.imwrite(str(tmp / name), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)):
                    raise OSError(f"out: could not write {out / name}")
                views.append({"image": name, "base_T_flange": flange.tolist()})
        (tmp / "views.json").write_text(json.dumps(views, indent=1))
        if out.exists():
            out.rmdir()  # empty (checked above)
        tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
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
        from reassembly.tactile.errors import TactileInputError
        from reassembly.tactile.learned_mask import OnnxContactSegmenter

        try:
            contact = OnnxContactSegmenter(cfg.models.contact_unet)
        except TactileInputError as e:
            raise RigConfigError(f"models.contact_unet: {e}") from None
    # Everything the run needs is checked before the rig moves or the run folder is made.
    _check_output(Path(cfg.run.out_dir) / "steps", "run.out_dir")
    db_parent = Path(cfg.database).parent
    if not db_parent.is_dir() and db_parent.resolve() != Path(cfg.run.out_dir).resolve():
        raise RigConfigError(f"database: the folder {db_parent} of {cfg.database} does not exist")
    summary = run(build_rig(cfg), seg, clf, contact=contact)
    print(json.dumps(summary, indent=1))
    return 0


def _number(lo: float, hi: float, kind: type = float) -> Any:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not (np.isfinite(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {text}")
        return v

    parse.__name__ = kind.__name__
    return parse


def main(argv: Sequence[str] | None = None) -> int:
    from hardware.calibration.handeye import METHODS

    p = ArgumentParser(prog="python -m hardware.cli", description=__doc__,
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
        c.add_argument("--method", choices=sorted(METHODS), default="park")
        c.add_argument("--intrinsics", choices=("file", "calibrate"), default="file")
        c.add_argument("--max-rms-px", type=_number(1e-6, 1e3), default=1.0)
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
    s.add_argument("--views", type=_number(3, 200, int), default=10)
    s.add_argument("--seed", type=_number(0, 2**32 - 1, int), default=0)
    s.set_defaults(fn=cmd_selftest_handeye)
    a = p.parse_args(argv)
    try:
        return a.fn(a)
    except (RigError, RigConfigError, OSError) as e:  # OSError: missing, unreadable or unwritable files
        return report(e)


if __name__ == "__main__":
    sys.exit(main())
