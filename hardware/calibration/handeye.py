"""Eye-in-hand calibration of the RGB-D camera from a board seen at several robot poses.

Data per view: the flange pose ``base_T_flange`` the robot reports and the board corners found
in the image.  solvePnP gives ``cam_T_board``; cv2.calibrateHandEye solves AX = XB for
X = ``flange_T_cam`` (= cam_in_flange).  The check re-projects the board through the whole chain
(base_T_board averaged over views, the robot pose and X) and reports the pixel error, which is
what matters for grasp poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from hardware.transforms import invert, make_pose

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK, "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF, "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


@dataclass(frozen=True)
class Board:
    """A chessboard: ``cols`` x ``rows`` inner corners, ``square`` metres."""

    cols: int = 9
    rows: int = 6
    square: float = 0.02

    def object_points(self) -> np.ndarray:
        """(N, 3) inner-corner coordinates in the board frame (z = 0), OpenCV's row-major order."""
        g = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square
        return np.c_[g, np.zeros(len(g))].astype(np.float64)


def detect_chessboard(image: np.ndarray, board: Board) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) or None when the whole board is not visible."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    pattern = (board.cols, board.rows)
    # The classic detector + sub-pixel refinement is ~100x faster; the sector-based one is the
    # fallback for blur and uneven light.
    ok, corners = cv2.findChessboardCorners(gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH)
    if ok:
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
        corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), crit)
    else:
        ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=cv2.CALIB_CB_ACCURACY)
    if not ok:
        return None
    return corners.reshape(-1, 2).astype(np.float64)


def board_pose(corners: np.ndarray, board: Board, K: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    """cam_T_board from detected corners (iterative PnP)."""
    ok, rvec, tvec = cv2.solvePnP(board.object_points(), corners.reshape(-1, 1, 2), K,
                                  np.zeros(5) if dist is None else dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("board_pose: solvePnP failed")
    return make_pose(cv2.Rodrigues(rvec)[0], tvec.ravel())


def calibrate_hand_eye(base_T_flange: Sequence[np.ndarray], cam_T_board: Sequence[np.ndarray],
                       method: str = "park") -> np.ndarray:
    """flange_T_cam (the camera's pose in the flange frame) from >= 3 views with varied rotations."""
    if len(base_T_flange) != len(cam_T_board):
        raise ValueError(f"calibrate_hand_eye: {len(base_T_flange)} robot poses but {len(cam_T_board)} board poses")
    if len(base_T_flange) < 3:
        raise ValueError(f"calibrate_hand_eye: need >= 3 views, got {len(base_T_flange)}")
    if method not in METHODS:
        raise ValueError(f"calibrate_hand_eye.method: one of {sorted(METHODS)}, got {method!r}")
    R, t = cv2.calibrateHandEye([T[:3, :3] for T in base_T_flange], [T[:3, 3] for T in base_T_flange],
                                [T[:3, :3] for T in cam_T_board], [T[:3, 3] for T in cam_T_board],
                                method=METHODS[method])
    return make_pose(R, t.ravel())


def average_pose(Ts: Sequence[np.ndarray]) -> np.ndarray:
    """Chordal mean of rotations (SVD projection of the sum) and mean translation."""
    U, _, Vt = np.linalg.svd(sum(T[:3, :3] for T in Ts))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_pose(R, np.mean([T[:3, 3] for T in Ts], axis=0))


@dataclass(frozen=True)
class HandEyeCheck:
    rms_px: float
    max_px: float
    per_view_px: list[float]
    board_spread_mm: float  # how far the per-view board-in-base estimates scatter
    n_views: int

    def to_dict(self) -> dict:
        return {"reprojection_rms_px": self.rms_px, "reprojection_max_px": self.max_px,
                "per_view_rms_px": self.per_view_px, "board_spread_mm": self.board_spread_mm, "n_views": self.n_views}


def check_hand_eye(cam_in_flange: np.ndarray, base_T_flange: Sequence[np.ndarray], corners: Sequence[np.ndarray],
                   board: Board, K: np.ndarray, dist: np.ndarray | None = None) -> HandEyeCheck:
    """Re-project the board through robot pose + hand-eye and compare with the detected corners."""
    dist = np.zeros(5) if dist is None else dist
    cam_T_board = [board_pose(c, board, K, dist) for c in corners]
    in_base = [Tf @ cam_in_flange @ Tb for Tf, Tb in zip(base_T_flange, cam_T_board, strict=True)]
    base_T_board = average_pose(in_base)
    spread = max(float(np.linalg.norm(T[:3, 3] - base_T_board[:3, 3])) for T in in_base) * 1000.0
    obj = board.object_points()
    per_view, all_err = [], []
    for Tf, c in zip(base_T_flange, corners, strict=True):
        cTb = invert(Tf @ cam_in_flange) @ base_T_board
        proj, _ = cv2.projectPoints(obj, cv2.Rodrigues(cTb[:3, :3])[0], cTb[:3, 3], K, dist)
        err = np.linalg.norm(proj.reshape(-1, 2) - c.reshape(-1, 2), axis=1)
        per_view.append(float(np.sqrt(np.mean(err ** 2))))
        all_err.append(err)
    e = np.concatenate(all_err)
    return HandEyeCheck(float(np.sqrt(np.mean(e ** 2))), float(e.max()), per_view, spread, len(corners))


def calibrate_intrinsics(corners: Sequence[np.ndarray], board: Board,
                         image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, float]:
    """(K, distortion, RMS px) with cv2.calibrateCamera, for cameras without trusted factory intrinsics."""
    obj = [board.object_points().astype(np.float32)] * len(corners)
    img = [c.reshape(-1, 1, 2).astype(np.float32) for c in corners]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, image_size, None, None)
    return K, dist.ravel(), float(rms)
