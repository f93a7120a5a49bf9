"""Fracture / intact structure of a closed contour: junctions where the break meets the intact outline.

Complete fractures of flat objects leave fragments whose outline alternates between intact runs
(a dish's rim arc, a pane's straight side) and fracture runs. Where a fracture face meets the
intact outline (a *junction*), two mating fragments meet at the same point, and the intact outline
continues from one fragment into the other with the same tangent (and, for a round object, on the
same circle). One junction correspondence therefore fixes a full rigid transform, and there are
only a handful per pair: far fewer and far more discriminative than correspondences between
smooth fracture segments, which slide along each other (the paper excludes intact facets from
complete-fracture matching; here they constrain the pose instead of being matched).

Orientation: closed contours are CCW, so if fragment A's intact run *ends* at a junction (the
contour turns into the break, ``kind = +1``: run start), the mate's contour comes out of the
break there and its intact run *starts* (``kind = -1``: run end), with the same direction of
travel along the intact outline.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reassembly.geometry import arc_lengths

RUN_START = 1  # intact -> fracture along the CCW contour
RUN_END = -1  # fracture -> intact


@dataclass
class Circle:
    centre: np.ndarray
    radius: float
    rms: float
    # 2x2 covariance of the centre (mm^2) where the fit provides one; residuals correlated along the
    # arc (a mask's smooth wobble) inflate it by their integrated autocorrelation.
    centre_cov: np.ndarray | None = None


@dataclass
class Junction:
    point: np.ndarray  # (2,) mm, between the last intact and the first fracture point
    tangent: np.ndarray  # (2,) unit direction of travel of the intact outline at the junction
    kind: int  # RUN_START or RUN_END
    intact_mm: float  # length of the adjacent intact run (longer runs give better tangents)


def circular_runs(sel: np.ndarray) -> list[np.ndarray]:
    """Contiguous runs of True in a circular bool array, as ordered index arrays."""
    idx = np.nonzero(sel)[0]
    if len(idx) == 0:
        return []
    if len(idx) == len(sel):
        return [idx]
    runs = np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1)
    if sel[0] and sel[-1] and len(runs) > 1:  # the run through the index origin
        runs = [np.concatenate([runs[-1], runs[0]])] + runs[1:-1]
    return runs


def _circle_rms(points: np.ndarray, centre: np.ndarray, radius: float) -> float:
    return float(np.sqrt(np.mean((np.linalg.norm(points - centre, axis=1) - radius) ** 2)))


def fit_circle(points: np.ndarray) -> Circle | None:
    """Algebraic (Kasa) circle fit; None when degenerate (collinear points)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 3:
        return None
    m = p.mean(axis=0)
    q = p - m
    A = np.column_stack([2 * q, np.ones(len(q))])
    b = np.sum(q * q, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:2]
    r2 = sol[2] + c @ c
    if not np.isfinite(r2) or r2 <= 0:
        return None
    r = float(np.sqrt(r2))
    return Circle(c + m, r, _circle_rms(q, c, r))


def _inward_normal(points: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Unit normal of an arc's chord, pointing to the ``inside`` point's side."""
    m = points.mean(axis=0)
    n = np.linalg.svd(points - m, full_matrices=False)[2][1]
    return n if n @ (inside - m) >= 0 else -n


def fit_circles_common_radius(points_a: np.ndarray, points_b: np.ndarray, inside_a: np.ndarray | None = None,
                              inside_b: np.ndarray | None = None,
                              loss_scale_mm: float = 0.5) -> tuple[Circle, Circle] | None:
    """Circles through two point sets that share one radius (two fragments of one round rim).

    Why: a short rim arc (a fragment with little intact outline, or a noisy segmentation mask)
    determines its own radius badly: 0.75 mm of boundary noise turns a 77 mm rim into a 30 mm
    circle with a low RMS, sometimes curving the wrong way. Mates share the rim, so the longer arc
    fixes the radius and the shorter one only its centre. ``inside_*`` (a point on the fragment's
    side of its rim, e.g. the outline centroid) say on which side each centre lies; the default
    is each arc's own fit. Robust (soft-L1) least squares over both sets, started from either
    arc's radius; each returned circle's ``rms`` is its own set's residual, so a pair from two
    different rims shows up as a large RMS on one side. None when a set is degenerate.
    """
    from scipy.optimize import least_squares

    pa, pb = np.asarray(points_a, dtype=float), np.asarray(points_b, dtype=float)
    ca, cb = fit_circle(pa), fit_circle(pb)
    if ca is None or cb is None:
        return None
    normals = [_inward_normal(p, c.centre if inside is None else np.asarray(inside, dtype=float))
               for p, c, inside in ((pa, ca, inside_a), (pb, cb, inside_b))]

    def residuals(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.linalg.norm(pa - x[:2], axis=1) - x[4], np.linalg.norm(pb - x[2:4], axis=1) - x[4]])

    best = None
    for r0 in {ca.radius, cb.radius}:
        x0 = np.concatenate([pa.mean(axis=0) + normals[0] * r0, pb.mean(axis=0) + normals[1] * r0, [r0]])
        sol = least_squares(residuals, x0, loss="soft_l1", f_scale=loss_scale_mm)
        if np.all(np.isfinite(sol.x)) and sol.x[4] > 0 and (best is None or sol.cost < best.cost):
            best = sol
    if best is None:
        return None
    x, r = best.x, float(best.x[4])
    covs = _centre_covariances(best.jac, residuals(x), len(pa))
    return (Circle(x[:2].copy(), r, _circle_rms(pa, x[:2], r), covs[0]),
            Circle(x[2:4].copy(), r, _circle_rms(pb, x[2:4], r), covs[1]))


def _autocorrelation_time(res: np.ndarray, max_lag: int = 50) -> float:
    """1 + 2 sum of the residuals' autocorrelation over positive lags, up to its first non-positive
    value: how many neighbouring points one independent residual spans."""
    r = res - res.mean()
    var = float(r @ r)
    if var <= 0:
        return 1.0
    tau = 1.0
    for k in range(1, min(max_lag, len(r) - 1)):
        rho = float(r[:-k] @ r[k:]) / var
        if rho <= 0:
            break
        tau += 2 * rho
    return tau


def _centre_covariances(jac: np.ndarray, res: np.ndarray, n_a: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Centre covariances of the common-radius fit from the Gauss-Newton normal matrix, each set's
    residual variance inflated by its autocorrelation time (points are ordered along their arc)."""
    w = np.empty(len(res))
    for sl in (slice(0, n_a), slice(n_a, len(res))):
        part = res[sl]
        w[sl] = np.mean(part**2) * _autocorrelation_time(part) if len(part) > 1 else 0.0
    try:
        # Weighted normal matrix: J^T diag(1 / w) J; its inverse is the parameter covariance.
        cov = np.linalg.inv(jac.T @ (jac / np.maximum(w, 1e-12)[:, None]))
    except np.linalg.LinAlgError:
        return None, None
    return cov[:2, :2], cov[2:4, 2:4]


def _clean_labels(arc_step: np.ndarray, fracture: np.ndarray, min_run_mm: float) -> np.ndarray:
    """Drop runs (of either label) shorter than ``min_run_mm``: label noise at corners, not structure."""
    lab = fracture.copy()
    for value in (True, False):
        for run in circular_runs(lab == value):
            if len(run) < len(lab) and arc_step[run].sum() < min_run_mm:
                lab[run] = not value
    return lab


def _tangent(pts: np.ndarray, max_radius_mm: float, at: np.ndarray | None = None) -> np.ndarray:
    """Direction of travel at ``at`` (default: the last point) of an ordered polyline: circle tangent
    if it is an arc (a chord direction would be off by half the subtended angle), else the principal
    direction."""
    travel = pts[-1] - pts[0]
    c = fit_circle(pts)
    if c is not None and c.radius < max_radius_mm and c.rms < 0.5:
        r = (pts[-1] if at is None else at) - c.centre
        t = np.array([-r[1], r[0]])
    else:
        t = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)[2][0]
    t = t / max(np.linalg.norm(t), 1e-12)
    return t if t @ travel >= 0 else -t


def _extend_on_curve(pts: np.ndarray, lab: np.ndarray, run: np.ndarray, max_radius_mm: float, snap_mm: float,
                     max_extend_mm: float) -> np.ndarray:
    """Grow an intact run at both ends over fracture-labelled points that still lie on its curve
    (the circle or line fitted to the run), up to ``max_extend_mm`` per end."""
    n = len(pts)
    c = fit_circle(pts[run])
    if c is not None and c.radius < max_radius_mm and c.rms < 0.5:
        def dist(p: np.ndarray) -> float:
            return abs(float(np.linalg.norm(p - c.centre)) - c.radius)
    else:
        m = pts[run].mean(axis=0)
        nrm = np.linalg.svd(pts[run] - m, full_matrices=False)[2][1]

        def dist(p: np.ndarray) -> float:
            return abs(float((p - m) @ nrm))
    idx = list(run)
    for direction in (1, -1):
        grown = 0.0
        while True:
            last = idx[-1] if direction == 1 else idx[0]
            nxt = (last + direction) % n
            if not lab[nxt] or nxt in (idx[0], idx[-1]):
                break
            grown += float(np.linalg.norm(pts[nxt] - pts[last]))
            if grown > max_extend_mm or dist(pts[nxt]) > snap_mm:
                break
            if direction == 1:
                idx.append(nxt)
            else:
                idx.insert(0, nxt)
    return np.asarray(idx)


def corner_positions(pts: np.ndarray, cum: np.ndarray, window_mm: float, corner_deg: float) -> list[int]:
    """Positions (into ``pts``, an open polyline with arc lengths ``cum``) of sharp corners.

    The turn at a point is the angle between the chords ``window_mm`` behind and ahead of it; a
    chord, not the local step, so a rasterised straight side (0.25 mm px) is not mistaken for a
    corner. Contiguous points over ``corner_deg`` are one corner, placed at their largest turn.
    """
    behind = np.searchsorted(cum, cum - window_mm, side="right") - 1
    ahead = np.searchsorted(cum, cum + window_mm, side="left")
    valid = (behind >= 0) & (ahead < len(pts))
    turn = np.zeros(len(pts))
    j = np.nonzero(valid)[0]
    if len(j) == 0:
        return []
    d1 = pts[j] - pts[behind[j]]
    d2 = pts[ahead[j]] - pts[j]
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    turn[j] = np.degrees(np.abs(np.arctan2(cross, np.sum(d1 * d2, axis=1))))
    sharp = turn > corner_deg
    out: list[int] = []
    for group in np.split(np.nonzero(sharp)[0], np.nonzero(np.diff(np.nonzero(sharp)[0]) > 1)[0] + 1):
        if len(group):
            out.append(int(group[np.argmax(turn[group])]))
    return out


def find_junctions(points: np.ndarray, fracture: np.ndarray, min_intact_mm: float = 8.0, fit_mm: float = 25.0,
                   min_run_mm: float = 3.0, max_radius_mm: float = 2000.0, snap_mm: float = 0.25,
                   max_extend_mm: float = 4.0, corner_deg: float = 45.0,
                   corner_window_mm: float = 2.0) -> tuple[list[Junction], np.ndarray]:
    """Junctions of a closed CCW contour with per-point fracture labels; returns (junctions, cleaned labels).

    The tangent is fitted on up to ``fit_mm`` of the intact run next to the junction; runs shorter
    than ``min_intact_mm`` give no junction (their direction would be noise). The junction is the
    corner where the outline leaves the intact curve, not where the labels switch: labels from a
    projected fracture face (or a dilated ground truth) eat up to ~2 mm into the intact outline,
    and the two mates' labels do so on both sides of the true corner.

    An intact run can turn a corner of the object (a pane's 90 deg corners): a tangent fitted across
    it points along neither side, so each junction uses only the piece of its run between the
    junction and the nearest corner (turn > ``corner_deg``), less ``corner_window_mm`` of rounding.
    The corner itself is no junction: both sides there are intact.
    """
    if not corner_window_mm > 0:
        raise ValueError(f"find_junctions: corner_window_mm must be > 0, got {corner_window_mm!r}")
    if not 0 < corner_deg <= 180:
        raise ValueError(f"find_junctions: corner_deg must lie in (0, 180], got {corner_deg!r}")
    pts = np.asarray(points, dtype=float)
    step = np.diff(arc_lengths(pts))  # step[i]: length of segment i -> i + 1
    lab = _clean_labels(step, np.asarray(fracture, dtype=bool), min_run_mm)
    out: list[Junction] = []
    if lab.all() or not lab.any():
        return out, lab
    for run in circular_runs(~lab):
        length = float(step[run[:-1]].sum())
        if length < min_intact_mm:
            continue
        # Intact run [i0 .. i1]: it ends at a RUN_START junction (next point is fracture) and begins
        # at a RUN_END junction (previous point is fracture). Tangents are fitted on the labelled run
        # (the grown ends bend into the corner) and evaluated at the grown ends.
        cum = np.concatenate([[0.0], np.cumsum(step[run[:-1]])])
        corners = corner_positions(pts[run], cum, corner_window_mm, corner_deg) if len(run) < len(pts) else []
        # The run's last side (after its last corner) ends at the RUN_START junction, its first side
        # (before its first corner) starts at the RUN_END one; without corners both are the whole run.
        last = run[cum >= cum[corners[-1]] + corner_window_mm] if corners else run
        first = run[cum <= cum[corners[0]] - corner_window_mm] if corners else run
        for side, kind in ((last, RUN_START), (first, RUN_END)):
            if len(side) < 3:
                continue
            side_cum = np.concatenate([[0.0], np.cumsum(step[side[:-1]])])
            side_mm = float(side_cum[-1])
            if side_mm < min_intact_mm:  # a short side between a corner and the break: tangent is noise
                continue
            grown = _extend_on_curve(pts, lab, side, max_radius_mm, snap_mm, max_extend_mm)
            if kind == RUN_START:
                end = pts[grown[-1]].copy()
                tail = side[side_cum >= side_mm - fit_mm]
                out.append(Junction(end, _tangent(pts[tail], max_radius_mm, end), RUN_START, side_mm))
            else:
                start = pts[grown[0]].copy()
                head = side[side_cum <= fit_mm]
                # fitted backwards from the run's first point, then turned to the direction of travel
                out.append(Junction(start, -_tangent(pts[head][::-1], max_radius_mm, start), RUN_END, side_mm))
    return out, lab


def intact_circle(points: np.ndarray, fracture: np.ndarray, max_rms_mm: float = 1.0, min_radius_mm: float = 10.0,
                  max_radius_mm: float = 1000.0, min_intact_mm: float = 15.0) -> Circle | None:
    """One circle through all intact points (a round object's rim), or None if they are not on one."""
    pts = np.asarray(points, dtype=float)
    intact = ~np.asarray(fracture, dtype=bool)
    step = np.diff(arc_lengths(pts))
    if step[intact].sum() < min_intact_mm:
        return None
    c = fit_circle(pts[intact])
    if c is None or not (min_radius_mm <= c.radius <= max_radius_mm) or c.rms > max_rms_mm:
        return None
    return c


def estimate_fracture(points: np.ndarray, window_mm: float = 4.0, max_dev_mm: float = 0.08,
                      min_run_mm: float = 6.0) -> np.ndarray:
    """Vision-only guess of the broken outline: intact outline is locally smooth (a rim arc, a straight
    side), a break is rough. A point is intact when a circle fitted to the +/- ``window_mm`` around it
    deviates by less than ``max_dev_mm`` (RMS); short runs are merged into their neighbours."""
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    step = np.diff(arc_lengths(pts))
    spacing = float(np.median(step))
    h = max(int(round(window_mm / max(spacing, 1e-9))), 2)
    idx = (np.arange(n)[:, None] + np.arange(-h, h + 1)[None]) % n
    rough = np.zeros(n, dtype=bool)
    for i in range(n):
        c = fit_circle(pts[idx[i]])
        if c is None:  # exactly collinear: smooth
            continue
        # Nearly straight windows fit huge circles; their RMS is still the deviation from smoothness.
        rough[i] = c.rms > max_dev_mm
    return _clean_labels(step, rough, min_run_mm)
