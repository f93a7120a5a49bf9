"""Side-press touch: a GelSight pad pressed on a fragment's edge face, turned into top-view edge points.

The rig's gripper closes two vertical gels on opposite edges of a fragment lying on the table
(hardware/geometry.py, hardware/sim/world.py). Geometry of one press, in the sensor frame of
``datagen.tactile_sim`` (mm, origin at the image centre on the gel's rest surface):

* pixel (row i, column j) sits at x = (j - (W-1)/2) * mm_per_px, y = (i - (H-1)/2) * mm_per_px;
  on the rig x (columns) runs horizontally **along the edge** and y (rows) runs **down**, across the
  pane's thickness;
* z is the pressing direction, from the gel into the object; the gel's undeformed (rest) surface is
  the plane z = 0 and the gel occupies z < 0;
* the object's surface nearest the gel at a pixel lies at depth z_s; where z_s < 0 the object has
  pushed the gel in by -z_s, which is the penetration the simulator renders and ``height_mm``
  (positive into the gel) reconstructs. The surface point is therefore (x, y, -height).

So, for each column, the fragment's outermost point towards the pad is the largest height over the
contact rows: (x_j, y_j, -max_i height[i, j]). The sensor pose (sensor -> base, metres, as the rig
reports it) carries it into the base frame, and dropping z gives the point of the top-view outline
in table mm. Columns the fragment does not touch (no contact, or a height under ``min_height_mm``:
the gel's elastic skirt and reconstruction noise) give no point: there the edge lies behind the
rest plane by an unknown amount.

``fuse_side_presses`` splices such touch points into a closed visual contour (table mm) in place of
the visual points on the arcs they cover, after a rigid correction towards the outline that is
bounded by the rig's pose uncertainty (``reassembly.contour.clamp_correction``, as the top-down
fusion ``fuse_contour`` does). The result is a ``reassembly.contour.FusedContour``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.contour import (
    FusedContour,
    ProfileAlignment,
    clamp_correction,
    project_to_contour,
    splice_touch,
)
from reassembly.geometry import apply_transform, arc_lengths, circular_interval, ensure_ccw
from reassembly.icp import icp_2d
from reassembly.types import TactileProfile

MAX_PRESS_TILT_DEG = 30.0  # a press direction steeper than this off the table plane is not a side press


@dataclass
class SidePress:
    """Touch points of one side press in table mm (top view), one per touched image column.

    ``height_mm``: the fragment's protrusion into the gel at the point (the max over contact rows);
    ``gradient``: d(height)/ds along the edge times the edge direction, in the table frame (a vector
    field independent of which way the columns run); ``z_mm``: the point's height in the base frame;
    ``press_dir``: unit press direction (gel -> fragment) projected on the table plane.
    """

    points_mm: np.ndarray
    height_mm: np.ndarray
    gradient: np.ndarray
    columns: np.ndarray
    z_mm: np.ndarray
    press_dir: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.points_mm)
        if self.points_mm.shape != (n, 2):
            raise ValueError(f"SidePress.points_mm: expected (N, 2), got {self.points_mm.shape}")
        for name, shape in (("height_mm", (n,)), ("gradient", (n, 2)), ("columns", (n,)), ("z_mm", (n,))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"SidePress.{name}: shape {np.shape(getattr(self, name))} != {shape}")

    def __len__(self) -> int:
        return len(self.points_mm)

    def to_json(self, decimals: int = 4) -> dict:
        return {"points_mm": np.round(self.points_mm, decimals).tolist(),
                "height_mm": np.round(self.height_mm, decimals).tolist(),
                "gradient": np.round(self.gradient, decimals).tolist(),
                "columns": self.columns.astype(int).tolist(), "z_mm": np.round(self.z_mm, decimals).tolist(),
                "press_dir": np.round(self.press_dir, 6).tolist(), "meta": dict(self.meta)}

    @classmethod
    def from_json(cls, d: dict) -> SidePress:
        n = len(d["points_mm"])
        return cls(np.asarray(d["points_mm"], dtype=float).reshape(n, 2), np.asarray(d["height_mm"], dtype=float),
                   np.asarray(d["gradient"], dtype=float).reshape(n, 2), np.asarray(d["columns"], dtype=int),
                   np.asarray(d["z_mm"], dtype=float), np.asarray(d["press_dir"], dtype=float), dict(d.get("meta", {})))


def check_sensor_pose(sensor_pose: np.ndarray, name: str = "sensor_pose") -> np.ndarray:
    """A 4x4 rigid sensor -> base transform (metres) whose press direction is near the table plane."""
    T = np.asarray(sensor_pose, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"side_press_points.{name}: expected a 4x4 sensor -> base transform, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise ValueError(f"side_press_points.{name}: non-finite entries")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"side_press_points.{name}: rotation part is not a proper rotation")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"side_press_points.{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    tilt = np.degrees(np.arcsin(min(1.0, abs(R[2, 2]))))
    if tilt > MAX_PRESS_TILT_DEG:
        raise ValueError(f"side_press_points.{name}: press direction (sensor z) is {tilt:.0f} deg off the table "
                         f"plane (> {MAX_PRESS_TILT_DEG:.0f}): not a side press")
    return T


def side_press_points(profile: TactileProfile, sensor_pose: np.ndarray, min_height_mm: float = 0.03,
                      min_height_fraction: float = 0.1) -> SidePress:
    """Top-view edge points (table mm) of one reconstructed side press.

    ``sensor_pose`` maps the sensor frame (mm-scaled by 1/1000: metres) into the base frame, e.g.
    ``rig.world.sensor_pose(side)`` or TCP pose @ nominal finger @ sensor_to_finger. A column gives a
    point where it has contact and its max height is at least ``min_height_mm`` and
    ``min_height_fraction`` of the press's max height. Empty (no rows) when nothing qualifies.
    """
    if not isinstance(profile, TactileProfile):
        raise ValueError(f"side_press_points.profile: expected a TactileProfile, got {type(profile).__name__}")
    T = check_sensor_pose(sensor_pose)
    if not (min_height_mm >= 0 and 0.0 <= min_height_fraction <= 1.0):
        raise ValueError(f"side_press_points.min_height_mm / min_height_fraction: got {min_height_mm}, "
                         f"{min_height_fraction}")
    height = np.asarray(profile.height_mm, dtype=float)
    contact = np.asarray(profile.contact_mask, dtype=bool)
    if not np.isfinite(height[contact]).all():
        raise ValueError("side_press_points.profile.height_mm: non-finite heights inside the contact")
    H, W = height.shape
    masked = np.where(contact, height, -np.inf)
    rows = np.argmax(masked, axis=0)
    hmax = masked[rows, np.arange(W)]
    touched = np.isfinite(hmax)
    peak = float(hmax[touched].max()) if touched.any() else 0.0
    keep = touched & (hmax >= max(min_height_mm, min_height_fraction * peak))
    s = profile.mm_per_px
    x_all = (np.arange(W) - (W - 1) / 2.0) * s
    R, t_mm = T[:3, :3], T[:3, 3] * 1000.0
    ex = R[:2, 0]
    ex = ex / max(np.linalg.norm(ex), 1e-12)
    press = R[:2, 2] / max(np.linalg.norm(R[:2, 2]), 1e-12)
    # d(height)/dx along the columns; a column next to an untouched one uses a one-sided difference.
    dh = np.full(W, np.nan)
    hk = np.where(keep, hmax, np.nan)
    left, right = np.roll(hk, 1), np.roll(hk, -1)
    left[0] = right[-1] = np.nan
    both = np.isfinite(left) & np.isfinite(right)
    dh[both] = (right[both] - left[both]) / (2 * s)
    only_r = ~both & np.isfinite(right)
    dh[only_r] = (right[only_r] - hk[only_r]) / s
    only_l = ~both & ~only_r & np.isfinite(left)
    dh[only_l] = (hk[only_l] - left[only_l]) / s
    dh = np.nan_to_num(dh)  # an isolated column: no slope information
    cols = np.nonzero(keep)[0]
    local = np.column_stack([x_all[cols], (rows[cols] - (H - 1) / 2.0) * s, -hmax[cols]])
    base = local @ R.T + t_mm
    return SidePress(points_mm=base[:, :2], height_mm=hmax[cols].astype(float),
                     gradient=dh[cols, None] * ex[None, :], columns=cols.astype(np.int64), z_mm=base[:, 2],
                     press_dir=press, meta={"peak_height_mm": peak, "touched_columns": int(touched.sum())})


@dataclass
class SidePressFusionConfig:
    touch_spacing_mm: float = 0.1  # binning of touch points along the contour
    icp_max_dist_mm: float = 2.0
    icp_max_iter: int = 60
    # The rig's pose uncertainty (robot + hand-eye + finger): the rigid correction of a press towards the
    # visual outline is clamped to it. ``register=False`` trusts the press pose as it is.
    pose_uncertainty_mm: float = 0.5
    pose_uncertainty_deg: float = 1.0
    register: bool = True
    max_silhouette_gap_mm: float = 5.0  # a press whose points are farther from the outline touched something else
    max_residual_mm: float = 1.0  # points farther than this from the press's median gap are outliers
    min_points: int = 10
    min_inlier_fraction: float = 0.5
    gap_columns: int = 8  # touched columns farther apart than this are separate arcs (vision stays between)
    # Anchor the visual outline on the touches: a shift of the *vision* points (touch stays where the pose
    # put it) along the press axis, capped at ``max_vision_shift_mm`` (``vision_shift_to_touch``). The
    # outline's own error there (centring estimate, perspective of a thick piece) exceeds the pose's.
    anchor_vision: bool = False
    max_vision_shift_mm: float = 3.0

    def __post_init__(self) -> None:
        v.positive(self, "touch_spacing_mm", "icp_max_dist_mm", "pose_uncertainty_mm", "pose_uncertainty_deg",
                   "max_silhouette_gap_mm", "max_residual_mm", "max_vision_shift_mm")
        v.positive_int(self, "icp_max_iter", "min_points", "gap_columns")
        v.unit_interval(self, "min_inlier_fraction")


def _runs_by_column(columns: np.ndarray, gap: int) -> np.ndarray:
    """Run label of each touch point: consecutive columns closer than ``gap`` share a run."""
    if len(columns) == 0:
        return np.zeros(0, dtype=int)
    order = np.argsort(columns)
    lab = np.empty(len(columns), dtype=int)
    lab[order] = np.concatenate([[0], np.cumsum(np.diff(columns[order]) > gap)])
    return lab


def _align_press(k: int, press: SidePress, visual: np.ndarray, tree: cKDTree,
                 cfg: SidePressFusionConfig) -> ProfileAlignment | tuple[np.ndarray, np.ndarray, float]:
    """Bounded registration of one press: (correction, inlier mask, rmse) or the rejected alignment."""
    pts = press.points_mm
    if len(pts) < cfg.min_points:
        return ProfileAlignment(k, np.eye(3), np.nan, len(pts), False, f"only {len(pts)} touch points")
    corr, rmse = np.eye(3), np.nan
    if cfg.register:
        res = icp_2d(pts, visual, max_iter=cfg.icp_max_iter, max_dist=cfg.icp_max_dist_mm, target_tree=tree)
        rmse = float(res.rmse)
        if res.n_inliers >= cfg.min_points:
            corr = clamp_correction(res.transform, pts.mean(axis=0), cfg.pose_uncertainty_mm,
                                    cfg.pose_uncertainty_deg)
    resid, _ = tree.query(apply_transform(corr, pts), k=1)
    near = resid <= cfg.max_silhouette_gap_mm
    if near.sum() < cfg.min_points:
        return ProfileAlignment(k, corr, rmse, int(near.sum()), False,
                                f"touch {float(np.median(resid)):.2f} mm from the visual outline")
    keep = near & (np.abs(resid - np.median(resid[near])) <= cfg.max_residual_mm)
    if keep.sum() < max(cfg.min_points, cfg.min_inlier_fraction * len(pts)):
        return ProfileAlignment(k, corr, rmse, int(keep.sum()), False, "too few inliers")
    return corr, keep, rmse


def vision_shift_to_touch(visual: np.ndarray, touch: np.ndarray, axis: np.ndarray, max_shift_mm: float,
                          iters: int = 5, min_facing: float = 0.5, min_points: int = 10) -> np.ndarray:
    """Shift (mm) of the closed outline ``visual`` along ``axis`` that best lays it on the ``touch`` points.

    Only along the press axis: that is where a side press measures the edge (and where the outline's
    centring estimate errs); a short patch at a corner cannot fix the other direction. Least squares
    of the signed gaps along the outline normals, over outline points facing the axis
    (|n . axis| >= ``min_facing``); clipped to ``max_shift_mm``; zero with fewer than ``min_points``."""
    from reassembly.icp import point_normals

    u = np.asarray(axis, dtype=float)
    u = u / max(np.linalg.norm(u), 1e-12)
    s = 0.0
    for _ in range(iters):
        moved = visual + s * u
        tree = cKDTree(moved)
        normals = point_normals(moved, tree)
        d, j = tree.query(touch)
        n = normals[j]
        f = n @ u
        keep = (d <= max_shift_mm + 1.0) & (np.abs(f) >= min_facing)
        if keep.sum() < min_points:
            break
        g = np.sum((touch[keep] - moved[j[keep]]) * n[keep], axis=1)
        s = float(np.clip(s + np.sum(g * f[keep]) / np.sum(f[keep] ** 2), -max_shift_mm, max_shift_mm))
    return s * u


def fuse_side_presses(contour_mm: np.ndarray, presses: Sequence[SidePress | None],
                      config: SidePressFusionConfig | None = None) -> FusedContour:
    """Splice side-press touch points into a closed visual contour (both in table mm).

    Per press: bounded ICP correction towards the outline (``config``), outliers dropped, then the
    points are projected on the contour's arc length and binned at ``touch_spacing_mm``; every
    contiguous touched run replaces the visual points on the arc it covers. ``None`` or empty presses
    are recorded as rejected alignments and leave vision in place. ``profile_index`` is the press index.
    """
    cfg = config or SidePressFusionConfig()
    c = np.asarray(contour_mm, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 3:
        raise ValueError(f"fuse_side_presses.contour_mm: expected (N>=3, 2), got {c.shape}")
    visual = ensure_ccw(c)
    vision_shift = np.zeros(2)
    if cfg.anchor_vision:
        usable = [p for p in presses if p is not None and len(p) >= cfg.min_points]
        if usable:
            pts = np.concatenate([p.points_mm for p in usable])
            near = cKDTree(visual).query(pts)[0] <= cfg.max_silhouette_gap_mm
            if near.sum() >= cfg.min_points:
                vision_shift = vision_shift_to_touch(visual, pts[near], usable[0].press_dir,
                                                     cfg.max_vision_shift_mm, min_points=cfg.min_points)
                visual = visual + vision_shift
    n = len(visual)
    cum = arc_lengths(visual)
    period = float(cum[-1])
    s_visual = cum[:-1]
    tree = cKDTree(visual)
    alignments: list[ProfileAlignment] = []
    parts: list[tuple[np.ndarray, ...]] = []  # (s, points, height, gradient, press index, run label)
    run_base = 0
    for k, press in enumerate(presses):
        if press is None or len(press) == 0:
            alignments.append(ProfileAlignment(k, np.eye(3), np.nan, 0, False, "no contact"))
            continue
        found = _align_press(k, press, visual, tree, cfg)
        if isinstance(found, ProfileAlignment):
            alignments.append(found)
            continue
        corr, keep, rmse = found
        pts = apply_transform(corr, press.points_mm[keep])
        R = corr[:2, :2]
        runs = _runs_by_column(press.columns[keep], cfg.gap_columns) + run_base
        run_base = int(runs.max()) + 1
        parts.append((project_to_contour(pts, visual, cum, tree), pts, press.height_mm[keep],
                      press.gradient[keep] @ R.T, np.full(len(pts), k), runs))
        alignments.append(ProfileAlignment(k, corr, rmse, int(keep.sum()), True))
    if not parts:
        out = FusedContour(visual - vision_shift, np.zeros(n, np.uint8), np.full(n, np.nan),
                           np.full((n, 2), np.nan), np.full(n, -1, np.int32), alignments)
        out.vision_shift_mm = np.zeros(2)  # no accepted touch: the outline stays where vision put it
        return out
    s_all, p_all, h_all, g_all, k_all, r_all = (np.concatenate([p[i] for p in parts]) for i in range(6))
    # Bin along arc length per run: one point per touch_spacing_mm, overlapping presses averaged.
    nbins = max(int(np.ceil(period / cfg.touch_spacing_mm)), 1)
    b = np.minimum((np.mod(s_all, period) / period * nbins).astype(int), nbins - 1)
    key = r_all * nbins + b
    used, inv = np.unique(key, return_inverse=True)
    cnt = np.bincount(inv)

    def mean(x: np.ndarray) -> np.ndarray:
        return np.bincount(inv, weights=x, minlength=len(used)) / cnt

    # Arc parameters are averaged as offsets from the bin start, so a bin at the seam does not wrap.
    b_used = used % nbins
    t_s = b_used * (period / nbins) + mean(np.mod(s_all, period) - b * (period / nbins))
    t_pts = np.column_stack([mean(p_all[:, 0]), mean(p_all[:, 1])])
    t_h = mean(h_all)
    t_g = np.column_stack([mean(g_all[:, 0]), mean(g_all[:, 1])])
    t_k = np.array([np.bincount(k_all[inv == u]).argmax() for u in range(len(used))], dtype=np.int32)
    t_r = used // nbins
    drop = np.zeros(n, dtype=bool)
    for r in np.unique(t_r):
        start, length = circular_interval(t_s[t_r == r], period)
        drop |= np.mod(s_visual - start, period) <= length
    out = splice_touch(visual, s_visual, ~drop, t_s, t_pts, t_h, t_g, t_k, alignments)
    out.vision_shift_mm = vision_shift  # what ``anchor_vision`` moved the vision points by (zeros when off)
    return out


__all__ = ["SidePress", "SidePressFusionConfig", "check_sensor_pose", "fuse_side_presses", "side_press_points",
           "vision_shift_to_touch"]
