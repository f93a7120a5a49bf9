"""Where a piece lies, from its record outline and the sampling grasp's touches.

The stored-data planner finds each piece on the table by fitting the table camera's outline onto the
piece's stored record (``StoredDataPlanner.align``). The camera is coarse (0.89 mm/px at the table) and
its segmentation error is smooth along the outline, so that fit is off by 0.15 mm RMS (median) on clean
masks and 0.48 mm with exp5's 0.75 mm noise (demo tuning seeds 100-109, 43 pieces). The sampling grasp
presses both Minis on the piece after it centred between the pads, so every touched column is a point of
the piece's edge in table mm (the simulated ones land within 0.05 mm of the true outline, median).
``refine_with_touches`` moves the record outline, as the camera placed it, onto those points: a rigid
correction (tx, ty, rotation about the outline's centroid) by point-to-line least squares, with the camera
fit as a Gaussian prior, so that directions the touches do not fix (the slide along a straight pad) stay
where the camera put them.

What limits it is the record, not the touch: where a noisy index image was fused with presses, the stored
outline is good to ~0.2 mm (the presses' 0.3 mm pose error), and a grasp's two short contacts then carry
that local error into the pose. So each press weighs by its grasp error and the record's own error where
it landed (``EdgeProfile.report["outline_sigma_mm"]``, written by the index stage), one measurement per
press (its points share both errors), against the camera prior (0.7 x the fit's ICP RMS). Measured on
the tuning seeds: clean 0.153 -> 0.099 mm median RMS, noisy 0.477 -> 0.414 mm (p90 0.87 -> 0.76).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.geometry import apply_transform, invert_transform, make_transform


@dataclass(frozen=True)
class TouchAlignConfig:
    """``grasp_sigma_mm``: a sampling-grasp touch point's own error (the rig's pose repeatability; the
    simulated touches land within 0.05 mm of the true outline, a UR5 repeats to 0.1 mm);
    ``record_sigma_mm``: the stored outline's error where it carries no per-point value
    (``outline_sigma_mm``); ``camera_sigma_mm``: the camera fit's translation error when the call gives
    none (the planner passes 0.7 x the fit's ICP RMS: demo tuning seeds 100-109, median fit error /
    median ICP RMS 0.61 clean, 0.69 with 0.75 mm noise); ``rotation_prior_ratio``: the camera fit's rotation
    error as arc length at the outline's radius of gyration, over its translation error (measured 0.3-0.5:
    the whole outline fixes the rotation better than the centroid); ``gate_mm``: touch points farther than
    this from the outline are not the piece's edge and are left out; ``min_points`` per press;
    ``max_correction_mm``: a larger correction is refused (reported, the camera fit kept)."""

    grasp_sigma_mm: float = 0.1
    record_sigma_mm: float = 0.3
    camera_sigma_mm: float = 0.4
    min_camera_sigma_mm: float = 0.1
    rotation_prior_ratio: float = 0.5
    gate_mm: float = 2.0
    min_points: int = 5
    iterations: int = 6
    max_correction_mm: float = 2.0

    def __post_init__(self) -> None:
        v.positive(self, "grasp_sigma_mm", "record_sigma_mm", "camera_sigma_mm", "min_camera_sigma_mm",
                   "rotation_prior_ratio", "gate_mm", "max_correction_mm")
        if not (isinstance(self.min_points, int) and self.min_points >= 1):
            v.fail(self, "min_points", "must be an integer >= 1", self.min_points)
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            v.fail(self, "iterations", "must be an integer >= 1", self.iterations)


@dataclass
class TouchAlignment:
    """``correction``: 3x3 rigid map (table mm) to apply after the camera fit; identity when refused."""

    correction: np.ndarray
    applied: bool
    reason: str
    presses_used: int = 0
    points_used: int = 0
    rms_before_mm: float | None = None
    rms_after_mm: float | None = None
    meta: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        c = np.asarray(self.meta.get("centre", (0.0, 0.0)), dtype=float)
        moved = self.correction[:2, :2] @ c + self.correction[:2, 2] - c
        return {"applied": self.applied, "reason": self.reason, "presses": self.presses_used,
                "points": self.points_used, "shift_mm": round(float(np.hypot(*moved)), 4),
                "camera_sigma_mm": self.meta.get("camera_sigma_mm"),
                "rotation_deg": round(float(np.degrees(np.arctan2(self.correction[1, 0], self.correction[0, 0]))), 4),
                "touch_rms_before_mm": None if self.rms_before_mm is None else round(self.rms_before_mm, 4),
                "touch_rms_after_mm": None if self.rms_after_mm is None else round(self.rms_after_mm, 4),
                **({"slide_mm": self.meta["slide_mm"]} if self.meta.get("slide_mm") is not None else {})}


def _rigid(tx: float, ty: float, theta: float, centre: np.ndarray) -> np.ndarray:
    """Rotation by ``theta`` about ``centre``, then the translation (tx, ty)."""
    M = make_transform(theta)
    M[:2, 2] = centre - M[:2, :2] @ centre + np.array([tx, ty])
    return M


def _press_residuals(M: np.ndarray, p: np.ndarray, tree: cKDTree, dense: np.ndarray, inward: np.ndarray,
                     gate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One press's touch points ``p`` (table mm) against the outline as ``M`` places it: their signed offsets
    along the nearest outline vertex's normal (of the 0.1 mm resampled outline), and that vertex and
    normal in table mm; points farther than ``gate`` from the outline are left out."""
    d, i = tree.query(apply_transform(invert_transform(M), p))  # nearest in the camera-fit frame
    ok = d <= gate
    q, nrm = apply_transform(M, dense[i[ok]]), inward[i[ok]] @ M[:2, :2].T
    return np.einsum("ij,ij->i", p[ok] - q, nrm), q, nrm


def refine_with_touches(outline_mm: np.ndarray, touches: Sequence[np.ndarray],
                        config: TouchAlignConfig | None = None, outline_sigma_mm: np.ndarray | None = None,
                        camera_sigma_mm: float | None = None, slide_axis: np.ndarray | None = None,
                        sliding: Sequence[bool] | None = None) -> TouchAlignment:
    """The rigid correction that moves ``outline_mm`` (closed, table mm, as the camera fit placed the record)
    onto the touch points (one (M, 2) array per press, table mm). ``outline_sigma_mm`` (N,): the stored
    outline's error per point (the index stage's, ``EdgeProfile.report["outline_sigma_mm"]``): a press
    weighs by its grasp error and the record's error where it touched. Raises on malformed input.

    ``sliding`` flags presses taken before a later grasp's centring moved the piece along ``slide_axis``
    (unit, table) by an amount the caller predicted from the camera fit: those presses share one more
    unknown, the error of that prediction, with the camera's sd as its prior (``meta["slide_mm"]``)."""
    from reassembly.geometry import resample_polyline, tangents_and_inward_normals

    cfg = config or TouchAlignConfig()
    outline = np.asarray(outline_mm, dtype=float)
    if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 8 or not np.isfinite(outline).all():
        raise ValueError(f"refine_with_touches.outline_mm: expected a finite (N >= 8, 2) outline, got "
                         f"shape {outline.shape}")
    flags = [False] * len(touches) if sliding is None else [bool(f) for f in sliding]
    if len(flags) != len(touches):
        raise ValueError(f"refine_with_touches.sliding: expected {len(touches)} flags, got {len(flags)}")
    axis = np.zeros(2)
    if any(flags):
        axis = np.asarray(slide_axis if slide_axis is not None else (np.nan, np.nan), dtype=float)
        if axis.shape != (2,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"refine_with_touches.slide_axis: expected a finite non-zero (2,) axis for the "
                             f"sliding presses, got {slide_axis!r}")
        axis = axis / np.linalg.norm(axis)
    presses = []
    for k, t in enumerate(touches):
        t = np.asarray(t, dtype=float)
        if t.ndim != 2 or t.shape[1] != 2 or not np.isfinite(t).all():
            raise ValueError(f"refine_with_touches.touches[{k}]: expected finite (M, 2) points, got shape {t.shape}")
        presses.append(t)
    if outline_sigma_mm is not None:
        sig = np.asarray(outline_sigma_mm, dtype=float)
        if sig.shape != (len(outline),) or not (np.isfinite(sig).all() and (sig > 0).all()):
            raise ValueError(f"refine_with_touches.outline_sigma_mm: expected {len(outline)} finite values > 0, "
                             f"got shape {sig.shape}")
    else:
        sig = np.full(len(outline), cfg.record_sigma_mm)
    cam = max(cfg.camera_sigma_mm if camera_sigma_mm is None else float(camera_sigma_mm), cfg.min_camera_sigma_mm)
    none = TouchAlignment(np.eye(3), False, "", meta={"camera_sigma_mm": round(cam, 4)})
    if not presses:
        none.reason = "no touch points"
        return none
    dense = resample_polyline(np.vstack([outline, outline[:1]]), spacing=0.1)[:-1]
    _, inward = tangents_and_inward_normals(dense)
    tree = cKDTree(dense)
    dense_sigma = sig[cKDTree(outline).query(dense)[1]]
    centre = dense.mean(axis=0)
    gyration = float(np.sqrt(np.mean(np.sum((dense - centre) ** 2, axis=1))))
    kept, press_sigma, slides = [], [], []
    for p, f in zip(presses, flags, strict=True):
        d, i = tree.query(p)
        p, i = p[d <= cfg.gate_mm], i[d <= cfg.gate_mm]
        if len(p) >= cfg.min_points:
            kept.append(p)
            slides.append(f)
            # The record's error is smooth along the outline and the grasp's pose error is one per press:
            # both are shared by the press's points, so the press is one measurement of its offset.
            press_sigma.append(float(np.hypot(cfg.grasp_sigma_mm, np.sqrt(np.mean(dense_sigma[i] ** 2)))))
    if not kept:
        none.reason = f"no press with >= {cfg.min_points} points within {cfg.gate_mm} mm of the outline"
        return none
    # Prior information: translation and rotation (as arc length at the radius of gyration) at the camera's sd,
    # and the sliding presses' shared slide (when any) at the camera's sd too.
    prior = np.diag([1.0 / cam ** 2, 1.0 / cam ** 2, gyration ** 2 / (cfg.rotation_prior_ratio * cam) ** 2,
                     1.0 / cam ** 2])
    M, slide = np.eye(3), 0.0
    rms_before = None

    def moved(p: np.ndarray, f: bool) -> np.ndarray:
        return p + slide * axis if f else p

    for _ in range(cfg.iterations):
        H = prior.copy()
        g = -prior @ np.array([*_params(M, centre), slide])  # pulls the correction back towards the camera fit
        sq, n = 0.0, 0
        cur = apply_transform(M, centre[None])[0]
        for p, ps, f in zip(kept, press_sigma, slides, strict=True):
            r, q, nrm = _press_residuals(M, moved(p, f), tree, dense, inward, cfg.gate_mm)
            if len(r) < cfg.min_points:
                continue
            lever = q - cur
            # Columns: minus the residual's derivative in (tx, ty, theta, slide).
            J = np.column_stack([nrm[:, 0], nrm[:, 1], lever[:, 0] * nrm[:, 1] - lever[:, 1] * nrm[:, 0],
                                 -(nrm @ axis) if f else np.zeros(len(r))])
            w = 1.0 / (ps ** 2 * len(r))  # one measurement per press
            H += w * J.T @ J
            g += w * J.T @ r
            sq += float(np.sum(r ** 2))
            n += len(r)
        if n == 0:
            break
        if rms_before is None:
            rms_before = float(np.sqrt(sq / n))
        step = np.linalg.solve(H, g)
        M = _rigid(step[0], step[1], step[2], cur) @ M
        slide += float(step[3])
    res = [_press_residuals(M, moved(p, f), tree, dense, inward, cfg.gate_mm)[0]
           for p, f in zip(kept, slides, strict=True)]
    after = float(np.sqrt(np.mean(np.concatenate(res) ** 2))) if sum(map(len, res)) else None
    shift = float(np.linalg.norm(apply_transform(M, centre[None])[0] - centre))
    meta = {"gyration_mm": round(gyration, 3), "centre": centre.tolist(), "camera_sigma_mm": round(cam, 4),
            "press_sigma_mm": [round(x, 4) for x in press_sigma], "slide_mm": round(slide, 4) if any(slides) else None}
    out = TouchAlignment(M, True, "refined", len(kept), int(sum(len(p) for p in kept)), rms_before, after, meta)
    if shift > cfg.max_correction_mm:
        return TouchAlignment(np.eye(3), False, f"correction {shift:.2f} mm > max_correction_mm "
                              f"{cfg.max_correction_mm}", len(kept), out.points_used, rms_before, after, meta)
    return out


def _params(M: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(tx, ty, theta) of M about ``centre`` (the translation of the centre, the rotation angle)."""
    moved = M[:2, :2] @ centre + M[:2, 2]
    return np.array([*(moved - centre), np.arctan2(M[1, 0], M[0, 0])])
