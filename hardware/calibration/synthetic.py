"""Synthetic hand-eye data: robot poses, a fixed board and the images the in-hand camera sees.

Used by the tests and by ``hardware.cli calibrate-handeye --synthetic`` as a self-check of the
whole chain (render -> detect -> PnP -> calibrateHandEye -> reprojection check).
"""

from __future__ import annotations

import cv2
import numpy as np

from hardware.calibration.handeye import Board
from hardware.transforms import invert, look_at, make_pose


def board_texture(board: Board, px_per_square: int = 40, margin_squares: int = 1) -> tuple[np.ndarray, float]:
    """Chessboard image with a white margin, and its scale (pixels per metre)."""
    nx, ny = board.cols + 1, board.rows + 1
    m = margin_squares * px_per_square
    img = np.full((ny * px_per_square + 2 * m, nx * px_per_square + 2 * m), 255, np.uint8)
    for j in range(ny):
        for i in range(nx):
            if (i + j) % 2 == 0:
                r0, c0 = m + j * px_per_square, m + i * px_per_square
                img[r0:r0 + px_per_square, c0:c0 + px_per_square] = 0
    return img, px_per_square / board.square


def render_board(board: Board, cam_T_board: np.ndarray, K: np.ndarray, size: tuple[int, int],
                 rng: np.random.Generator | None = None, noise: float = 2.0) -> np.ndarray:
    """Grey image (H, W) of the board at ``cam_T_board`` through pinhole K (no distortion)."""
    tex, ppm = board_texture(board)
    # Board-frame origin = first inner corner, one square + margin inside the texture.
    off = 2 * board.square
    S = np.array([[1 / ppm, 0, -off], [0, 1 / ppm, -off], [0, 0, 1]])  # texture px -> board metres (z=0)
    P = K @ np.c_[cam_T_board[:3, :2], cam_T_board[:3, 3]]
    H = P @ S
    img = cv2.warpPerspective(tex, H, size, flags=cv2.INTER_AREA, borderValue=128)
    if rng is not None and noise > 0:
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return img


def synthetic_views(rng: np.random.Generator, cam_in_flange: np.ndarray, base_T_board: np.ndarray, board: Board,
                    n_views: int = 10, distance: tuple[float, float] = (0.3, 0.45),
                    tilt_deg: float = 25.0) -> list[np.ndarray]:
    """Flange poses from which the camera looks at the board centre from varied directions."""
    centre = base_T_board @ np.array([board.cols * board.square / 2, board.rows * board.square / 2, 0.0, 1.0])
    poses = []
    for _ in range(n_views):
        d = rng.uniform(*distance)
        tilt = np.radians(rng.uniform(5.0, tilt_deg))
        az = rng.uniform(-np.pi, np.pi)
        eye = centre[:3] + d * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        cam = look_at(eye, centre[:3], up=(0.0, 1.0, 0.0))
        roll = make_pose(cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-0.4, 0.4)]))[0], [0, 0, 0])
        poses.append(cam @ roll @ invert(cam_in_flange))
    return poses
