"""The table frame the planner works in: camera pixels <-> table mm, grasp lines and what a grasp does.

Contours, placements and database masks are in TABLE MM: (x, y) of the robot base frame in mm on the
table plane. The camera image is a perspective view whose (column, row) axes are mirrored relative to
(x, y) (a camera looking down: det d(uv)/d(xy) < 0), and one mm/px scale does not make a tilted view
metric, so every mask point is mapped through its own pixel ray onto the table before any matching
(docs/hardware.md, "Frames").
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hardware.transforms import invert, make_pose

TABLE_Z = 0.0  # table top in the robot base frame (conf: safety.workspace_min z is just above it)
PAD_HALF_WIDTH_MM = 9.3  # half the GelSight Mini's sensing area across the closing axis (18.6 x 14 mm)
GRASP_SEARCH_MM = 60.0  # half-length of the closing-axis strip searched for the fragment's extent


def pixel_to_table(uv: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray, z: float = TABLE_Z) -> np.ndarray:
    """Intersect the pixel's viewing ray with the horizontal plane at height ``z`` (base frame).

    Depth on transparent fragments is unreliable (the sensor sees through or past them), so
    points on fragments lying flat are placed on the table plane instead of trusting depth.
    """
    ray_cam = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    ray = cam_in_base[:3, :3] @ ray_cam
    o = cam_in_base[:3, 3]
    if abs(ray[2]) < 1e-9:
        raise ValueError("pixel_to_table: viewing ray parallel to the table")
    return o + ray * (z - o[2]) / ray[2]


def table_to_pixel(p: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray) -> np.ndarray:
    """The pixel a base-frame point projects to (the inverse of ``pixel_to_table`` on its plane)."""
    c = invert(cam_in_base) @ np.array([*p[:3], 1.0])
    uv = K @ (c[:3] / c[2])
    return uv[:2]


def mm_per_px_on_table(K: np.ndarray, cam_in_base: np.ndarray, at_uv: np.ndarray) -> float:
    """The image scale on the table at pixel ``at_uv`` (one pixel step along the columns)."""
    p0 = pixel_to_table(at_uv, K, cam_in_base)
    p1 = pixel_to_table(at_uv + np.array([1.0, 0.0]), K, cam_in_base)
    return float(np.linalg.norm(p1 - p0) * 1000.0)


def sampling_pose(p1: np.ndarray, p2: np.ndarray, z_tcp: float) -> np.ndarray:
    """TCP pose midway between two table points, tool down, fingers closing along p1 -> p2."""
    y = np.array([p2[0] - p1[0], p2[1] - p1[1], 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    mid = (np.asarray(p1) + np.asarray(p2)) / 2
    return make_pose(np.stack([x, y, z], axis=1), [mid[0], mid[1], z_tcp])


def table_contour_mm(mask: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray, spacing_mm: float = 0.5) -> np.ndarray:
    """The mask's outer boundary on the table, (x, y) mm in the base frame, CCW in (x, y), resampled."""
    from reassembly.geometry import ensure_ccw, mask_to_contour, resample_polyline

    px = mask_to_contour(mask)
    pts = np.array([pixel_to_table(p, K, cam_in_base)[:2] for p in px]) * 1000.0
    return ensure_ccw(resample_polyline(pts, spacing=spacing_mm))


def rasterize_origin_mm(contour_mm: np.ndarray, mm_per_px: float, pad_px: int = 4) -> np.ndarray:
    """Table mm of pixel (0, 0) of ``rasterize_table``'s mask: its mask mm plus this is table mm."""
    return np.asarray(contour_mm, dtype=np.float64).min(axis=0) - pad_px * mm_per_px


def rasterize_table(contour_mm: np.ndarray, mm_per_px: float, pad_px: int = 4) -> np.ndarray:
    """A top-down (column = x, row = y) mask of a table-mm contour: the database / reference-scan frame."""
    import cv2

    lo = rasterize_origin_mm(contour_mm, mm_per_px, pad_px)
    size = np.ceil((contour_mm.max(axis=0) - lo) / mm_per_px).astype(int) + pad_px + 1
    img = np.zeros((int(size[1]), int(size[0])), np.uint8)
    px = np.round((contour_mm - lo) / mm_per_px * 16).astype(np.int32)
    cv2.fillPoly(img, [px.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    return img


def grasp_line(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(TCP foot on the table in mm, unit closing direction) of a tool-down TCP pose."""
    d = np.asarray(pose)[:2, 1]
    return np.asarray(pose)[:2, 3] * 1000.0, d / np.linalg.norm(d)


def centring_shift_mm(contour_mm: np.ndarray, pose: np.ndarray, pad_half_mm: float) -> np.ndarray:
    """Where a self-centring parallel gripper closing at ``pose`` pushes the fragment (mm, table).

    Both fingers close symmetrically, so the first to touch slides the fragment until both touch:
    the fragment's extent along the closing axis inside the pad strip ends centred on the TCP.  The
    image the plan uses was taken before the sampling grasp, so this shift is applied to the outline.
    """
    foot, d = grasp_line(pose)
    side = np.array([-d[1], d[0]])
    rel = np.asarray(contour_mm) - foot
    along, lateral = rel @ d, rel @ side
    near = (np.abs(lateral) < pad_half_mm) & (np.abs(along) < GRASP_SEARCH_MM)
    if near.sum() < 2:
        return np.zeros(2)
    return -0.5 * (along[near].min() + along[near].max()) * d


def reflect_about_grasp(contour_mm: np.ndarray, pose: np.ndarray, keep_order: bool = False) -> np.ndarray:
    """The footprint after ``TurnOver.turn_over`` at ``pose``: reflected about the grasp line (a
    contour comes back CCW again unless ``keep_order``, for point sets that must stay paired)."""
    from reassembly.planning import reflect_about_line

    return reflect_about_line(contour_mm, *grasp_line(pose), keep_order=keep_order)


def reflect_fused_about_grasp(fc: Any, pose: np.ndarray) -> Any:
    """``reflect_about_grasp`` for a FusedContour: points and gradients reflected, order reversed so
    it stays CCW, per-point provenance kept."""
    from reassembly.contour import FusedContour

    foot, d = grasp_line(pose)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    pts = (fc.points_mm - foot) @ R.T + foot
    return FusedContour(pts[::-1].copy(), fc.source[::-1].copy(), fc.height_mm[::-1].copy(),
                        (fc.gradient @ R.T)[::-1].copy(), fc.profile_index[::-1].copy(), list(fc.alignments))


def reflection_about_grasp(pose: np.ndarray) -> np.ndarray:
    """3x3 table-mm reflection about a tool-down pose's grasp line (``reflect_about_grasp`` as a matrix)."""
    foot, d = grasp_line(pose)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    M = np.eye(3)
    M[:2, :2], M[:2, 2] = R, foot - R @ foot
    return M


def placement_target(pose: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The TCP pose that puts the fragment held at ``pose`` where table-mm transform ``P`` moves it.

    The TCP's foot on the table and the closing direction are moved by P (both are fixed by a
    turn-over about the closing axis, so the same holds for a turned fragment); height is kept."""
    foot, d = grasp_line(pose)
    q = (P @ np.array([*foot, 1.0]))[:2] / 1000.0
    dq = P[:2, :2] @ d
    half = 0.01 * dq / np.linalg.norm(dq)
    return sampling_pose(np.array([*(q - half), TABLE_Z]), np.array([*(q + half), TABLE_Z]), pose[2, 3])
