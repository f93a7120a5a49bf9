"""Sensor calibration, fitted from ball presses: a light matrix S (linear) or a polynomial normal model.

A ball of known radius pressed into the gel gives known normals inside its contact circle:
n = (x - cx, y - cy, sqrt(R^2 - r^2)) / R (mm, image frame).  The linear model solves
I/B - 1 = S (n - e_z) for the nine entries of S by least squares (exact on the simulator's
Lambertian optics); an optional quadratic per-channel gain g_c(x, y) absorbs illumination
non-uniformity the background ratio does not cancel.  The polynomial model (``nonlinear.py``) maps
(I/B - 1, pixel position) to the normal and is what a real GelSight Mini needs.

Every calibration is validated when it is built or loaded (finite values, shapes, mm/px > 0, a light
matrix that is not all zero or singular), so a bad file is a one-line error naming the file and field
instead of silently wrong heights.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy import ndimage

from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.imageio import as_rgb_float
from reassembly.tactile.masks import edge_mask, threshold_contact
from reassembly.tactile.nonlinear import check_poly, fit_poly, poly_gradient, position_grid
from reassembly.tactile.photometric import photometric_stereo

CALIBRATION_VERSION = 2
DEFAULT_CALIBRATION_FILE = "default_calibration.json"
# Shipped calibrations by name (package data): the simulator's nominal sensor, and a real GelSight
# Mini fitted on the calibration half of the Taxim recordings (see taxim_data.py, docs/tactile.md).
SHIPPED = {"default": DEFAULT_CALIBRATION_FILE, "gelsight_mini_real": "gelsight_mini_real.json"}
MODELS = ("linear", "poly")


def _finite_number(value: object, name: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TactileInputError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0):
        raise TactileInputError(f"{name}: must be a finite number{' > 0' if positive else ''}, got {value!r}")
    return v


@dataclass
class Calibration:
    light_matrix: np.ndarray  # (3, 3), rows = camera R, G, B
    mm_per_px: float
    image_size: tuple[int, int] | None = None  # (W, H) it was fitted at
    gain_poly: np.ndarray | None = None  # (3, 6) coefficients of [1, u, v, u^2, uv, v^2], u, v in [-1, 1]
    residual: float | None = None  # RMS of the fit (I/B - 1 for linear, normal components for poly)
    meta: dict = field(default_factory=dict)
    # Polynomial normal model (nonlinear.py): {degree, position_degree, scale, coef (F, 3)}; None = linear.
    poly: dict | None = None
    # Real gels bulge around a press: a halo of shading 1.5-2x the contact's size.  The contact is the
    # region around the deepest point indented at least this fraction of the press depth (fitted on the
    # calibration presses); None = the whole thresholded region (exact on the simulator).
    contact_level: float | None = None

    def __post_init__(self) -> None:
        try:
            lm = np.asarray(self.light_matrix, dtype=np.float64)
        except (TypeError, ValueError):
            raise TactileInputError("Calibration.light_matrix: not a numeric (3, 3) array") from None
        if lm.shape != (3, 3) or not np.isfinite(lm).all():
            raise TactileInputError(f"Calibration.light_matrix: expected finite (3, 3), got {lm.shape}"
                                    + ("" if lm.shape != (3, 3) else " with NaN or inf"))
        if not np.any(lm):
            raise TactileInputError("Calibration.light_matrix: all zero (no light response)")
        if np.linalg.cond(lm) > 1e8:
            raise TactileInputError("Calibration.light_matrix: singular (the three channels are not independent)")
        self.light_matrix = lm
        self.mm_per_px = _finite_number(self.mm_per_px, "Calibration.mm_per_px", positive=True)
        if self.image_size is not None:
            size = tuple(self.image_size)
            if len(size) != 2 or not all(isinstance(v, int | np.integer) and not isinstance(v, bool)
                                         and v > 0 for v in size):
                raise TactileInputError(
                    f"Calibration.image_size: expected two positive integers (W, H), got {self.image_size!r}"
                )
            self.image_size = (int(size[0]), int(size[1]))
        if self.gain_poly is not None:
            try:
                gp = np.asarray(self.gain_poly, dtype=np.float64)
            except (TypeError, ValueError):
                raise TactileInputError("Calibration.gain_poly: not a numeric (3, 6) array") from None
            if gp.shape != (3, 6):
                raise TactileInputError(f"Calibration.gain_poly: expected (3, 6), got {gp.shape}")
            if not np.isfinite(gp).all():
                raise TactileInputError("Calibration.gain_poly: contains NaN or inf")
            if not np.any(gp[:, 0]):
                raise TactileInputError("Calibration.gain_poly: zero constant gain (would divide by zero)")
            self.gain_poly = gp
        if self.residual is not None:
            self.residual = _finite_number(self.residual, "Calibration.residual")
        if not isinstance(self.meta, dict):
            raise TactileInputError(f"Calibration.meta: expected an object, got {type(self.meta).__name__}")
        if self.poly is not None:
            self.poly = check_poly(self.poly, "Calibration")
        if self.contact_level is not None:
            self.contact_level = _finite_number(self.contact_level, "Calibration.contact_level")
            if not 0 < self.contact_level < 1:
                raise TactileInputError(f"Calibration.contact_level: must be in (0, 1), got {self.contact_level}")

    @property
    def model(self) -> str:
        return "poly" if self.poly is not None else "linear"

    def gain(self, shape: tuple[int, int]) -> np.ndarray | None:
        """Per-pixel gain (H, W, 3) from ``gain_poly``, or None."""
        if self.gain_poly is None:
            return None
        return _poly_basis(shape) @ self.gain_poly.T

    def gradient(self, diff: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        """G (H, W, 2) at ``mask`` pixels of a (gain-corrected) I/B - 1 image, with this model."""
        if self.poly is None:
            return photometric_stereo(diff, mask, self.light_matrix)
        m = np.ones(diff.shape[:2], bool) if mask is None else np.asarray(mask, bool)
        return poly_gradient(diff, m, self.poly)

    def to_dict(self) -> dict:
        return {
            "version": CALIBRATION_VERSION,
            "model": self.model,
            "light_matrix": self.light_matrix.tolist(),
            "mm_per_px": float(self.mm_per_px),
            "image_size": list(self.image_size) if self.image_size else None,
            "gain_poly": None if self.gain_poly is None else self.gain_poly.tolist(),
            "poly": None if self.poly is None else {**self.poly, "coef": np.asarray(self.poly["coef"]).tolist()},
            "contact_level": self.contact_level,
            "residual": self.residual,
            "meta": self.meta,
        }

    def save(self, path: str | Path) -> None:
        """Atomic write (temp file in the same folder, then rename): no half-written calibration."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a calibration is an ordinary file
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def from_dict(cls, d: dict, source: str = "calibration") -> Calibration:
        for key in ("light_matrix", "mm_per_px"):
            if key not in d:
                raise TactileInputError(f"{source}: missing field '{key}'")
        model = d.get("model", "linear")
        if model not in MODELS:
            raise TactileInputError(f"{source}: model: expected one of {MODELS}, got {model!r}")
        if model == "poly" and d.get("poly") is None:
            raise TactileInputError(f"{source}: poly: missing (model is 'poly')")
        size = d.get("image_size")
        if size is not None and not isinstance(size, list | tuple):
            raise TactileInputError(f"{source}: Calibration.image_size: expected [W, H], got {size!r}")
        try:
            return cls(
                light_matrix=d["light_matrix"],
                mm_per_px=d["mm_per_px"],
                image_size=tuple(size) if size else None,
                gain_poly=d.get("gain_poly"),
                residual=d.get("residual"),
                meta=d.get("meta", {}),
                poly=d.get("poly") if model == "poly" else None,
                contact_level=d.get("contact_level"),
            )
        except TactileInputError as exc:
            raise TactileInputError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise TactileInputError(f"{path}: no such calibration file") from None
        except IsADirectoryError:
            raise TactileInputError(f"{path}: is a folder, not a calibration file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise TactileInputError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(d, dict):
            raise TactileInputError(f"{path}: expected a JSON object")
        try:
            return cls.from_dict(d, source=str(path))
        except TactileInputError:
            raise
        except (TypeError, ValueError) as exc:
            raise TactileInputError(f"{path}: bad calibration field ({exc})") from None


def shipped_calibration(name: str) -> Calibration:
    """A calibration shipped with the package, by name (``SHIPPED``)."""
    if name not in SHIPPED:
        raise TactileInputError(f"calibration: unknown shipped calibration {name!r} (have {sorted(SHIPPED)})")
    text = resources.files("reassembly.tactile").joinpath(SHIPPED[name]).read_text()
    return Calibration.from_dict(json.loads(text), source=SHIPPED[name])


def default_calibration() -> Calibration:
    """The calibration shipped with the package; it matches the simulator's nominal sensor."""
    return shipped_calibration("default")


def resolve_calibration(spec: str | Path | None) -> Calibration:
    """A calibration from a file path, a shipped name (e.g. ``gelsight_mini_real``) or None (default)."""
    if spec is None:
        return default_calibration()
    if isinstance(spec, str) and spec in SHIPPED and not Path(spec).exists():
        return shipped_calibration(spec)
    return Calibration.load(spec)


def _poly_basis(shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    v, u = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


def normalised_difference(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """I/B - 1: the ratio to the untouched frame cancels vignetting and LED fall-off per pixel."""
    f = as_rgb_float(frame, "frame")
    b = as_rgb_float(background, "background")
    if f.shape != b.shape:
        raise TactileInputError(f"background: shape {b.shape} does not match frame {f.shape}")
    return f / np.maximum(b, 2.0 / 255.0) - 1.0


def fit_circle(mask: np.ndarray) -> tuple[float, float, float]:
    """(cx, cy, r) in pixels of a roughly circular region, by an algebraic fit to its boundary."""
    rows, cols = np.nonzero(edge_mask(mask))
    if rows.size < 8:
        raise TactileInputError("ball press: contact region too small to fit a circle")
    a = np.stack([cols, rows, np.ones_like(cols)], axis=1).astype(np.float64)
    b = cols.astype(np.float64) ** 2 + rows.astype(np.float64) ** 2
    (p, q, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = p / 2, q / 2
    return float(cx), float(cy), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))


def detect_contact_circle(diff: np.ndarray, threshold: float | None = None) -> tuple[float, float, float]:
    """Centre and radius (px) of the ball's contact circle: the largest thresholded region."""
    mask = threshold_contact(diff, threshold)
    labels, n = ndimage.label(mask)
    if n == 0:
        raise TactileInputError("ball press: no contact found in the difference image")
    sizes = ndimage.sum(mask, labels, index=np.arange(1, n + 1))
    return fit_circle(labels == 1 + int(np.argmax(sizes)))


def ball_normals(
    shape: tuple[int, int], circle: tuple[float, float, float], radius_mm: float, mm_per_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Normals (H, W, 3) of a ball of ``radius_mm`` centred on ``circle`` and where they are valid."""
    cx, cy, _ = circle
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (xx - cx) * mm_per_px
    y = (yy - cy) * mm_per_px
    z2 = radius_mm**2 - x * x - y * y
    valid = z2 > 0
    n = np.stack([x, y, np.sqrt(np.maximum(z2, 0.0))], axis=-1) / radius_mm
    return n, valid


def fit_contact_level(cal: Calibration, frames: list[np.ndarray], background: np.ndarray,
                      circle_masks: list[np.ndarray]) -> tuple[float, float]:
    """The ``contact_level`` whose contact masks best match the presses' circles: (level, mean IoU)."""
    from reassembly.tactile.pipeline import reconstruct  # the pipeline imports this module

    grid = np.round(np.arange(0.10, 0.71, 0.025), 3)
    scores = np.zeros(grid.size)
    for frame, truth in zip(frames, circle_masks, strict=True):
        for k, level in enumerate(grid):
            m = reconstruct(frame, background, cal, contact_level=float(level)).contact_mask
            scores[k] += (m & truth).sum() / max((m | truth).sum(), 1)
    best = int(np.argmax(scores))
    return float(grid[best]), float(scores[best] / len(frames))


def calibrate_from_ball_presses(
    frames: list[np.ndarray],
    background: np.ndarray,
    ball_radius_mm: float,
    mm_per_px: float,
    inner_fraction: float = 0.6,
    fit_gain: bool = False,
    threshold: float | None = None,
    circles: list[tuple[float, float, float]] | None = None,
    model: str = "linear",
    degree: int = 3,
    position_degree: int = 1,
    fit_contact: bool = False,
    seed: int = 0,
) -> Calibration:
    """Fit S (linear) or the polynomial normal model (``model="poly"``) from ball-press frames.

    ``circles`` gives each press's contact circle (cx, cy, r) in pixels (e.g. annotated); None detects
    it as the largest thresholded region.  Only pixels within ``inner_fraction`` of each contact radius
    are used: at the rim the gel cannot follow the ball, so the known-normal model does not hold there.
    The poly model also learns that untouched gel (beyond 2.5 contact radii) is flat.  ``fit_contact``
    fits ``contact_level`` so the contact masks match the circles (the true contact, not its halo).
    """
    if not frames:
        raise TactileInputError("frames: need at least one ball-press frame")
    ball_radius_mm = _finite_number(ball_radius_mm, "ball_radius_mm", positive=True)
    mm_per_px = _finite_number(mm_per_px, "mm_per_px", positive=True)
    if model not in MODELS:
        raise TactileInputError(f"model: expected one of {MODELS}, got {model!r}")
    if not 0 < inner_fraction <= 1:
        raise TactileInputError(f"inner_fraction: must be in (0, 1], got {inner_fraction}")
    if model == "poly" and fit_gain:
        raise TactileInputError("fit_gain: only for the linear model (the poly model has its own position terms)")
    if circles is not None and len(circles) != len(frames):
        raise TactileInputError(f"circles: {len(circles)} circles for {len(frames)} frames")
    bg = as_rgb_float(background, "background")
    h, w = bg.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    rows_a, rows_b, pix, used_circles, diffs, flat_pix = [], [], [], [], [], []
    for i, frame in enumerate(frames):
        f = as_rgb_float(frame, f"frames[{i}]")
        if f.shape != bg.shape:
            raise TactileInputError(f"frames[{i}]: shape {f.shape} does not match background {bg.shape}")
        diff = f / np.maximum(bg, 2.0 / 255.0) - 1.0
        diffs.append(diff)
        if circles is not None:
            try:
                circle = tuple(_finite_number(v, f"circles[{i}]") for v in circles[i])
            except TypeError:
                raise TactileInputError(f"circles[{i}]: expected (cx, cy, r)") from None
            if len(circle) != 3 or circle[2] <= 0:
                raise TactileInputError(f"circles[{i}]: expected (cx, cy, r > 0), got {circles[i]!r}")
        else:
            try:
                circle = detect_contact_circle(diff, threshold)
            except TactileInputError as exc:
                raise TactileInputError(f"frames[{i}]: {exc}") from None
        used_circles.append(circle)
        n, valid = ball_normals((h, w), circle, ball_radius_mm, mm_per_px)
        dist = np.hypot(xx - circle[0], yy - circle[1])
        use = valid & (dist < inner_fraction * circle[2])
        if use.sum() < 10:
            raise TactileInputError(
                f"frames[{i}]: contact circle too small ({circle[2]:.1f} px = {circle[2] * mm_per_px:.3g} mm "
                f"at {mm_per_px:g} mm/px) or the ball radius too small for it"
            )
        rows_a.append(n[use] - np.array([0.0, 0.0, 1.0]))
        rows_b.append(diff[use])
        pix.append(np.flatnonzero(use.ravel()))
        flat_pix.append((i, np.flatnonzero((dist > 2.5 * circle[2]).ravel())))
    a = np.concatenate(rows_a)
    b = np.concatenate(rows_b)
    st, *_ = np.linalg.lstsq(a, b, rcond=None)
    s = st.T
    gain_poly = None
    poly = None
    if fit_gain:
        basis = _poly_basis((h, w)).reshape(-1, 6)[np.concatenate(pix)]
        pred = a @ s.T
        gain_poly = np.zeros((3, 6))
        for c in range(3):
            gain_poly[c], *_ = np.linalg.lstsq(basis * pred[:, c : c + 1], b[:, c], rcond=None)
        # Refit S on the gain-corrected data so the two factors stay consistent.
        g = basis @ gain_poly.T
        st, *_ = np.linalg.lstsq(a, b / g, rcond=None)
        s = st.T
        resid = b - g * (a @ s.T)
        rms = float(np.sqrt(np.mean(resid**2)))
    elif model == "linear":
        rms = float(np.sqrt(np.mean((b - a @ s.T) ** 2)))
    if model == "poly":
        # Untouched gel: as many flat samples as contact samples, drawn with a seeded RNG.
        rng = np.random.default_rng(seed)
        per = max(1, a.shape[0] // len(frames))
        fd, fp = [], []
        for i, idx in flat_pix:
            pick = rng.choice(idx, size=min(per, idx.size), replace=False) if idx.size else idx
            fd.append(diffs[i].reshape(-1, 3)[pick])
            fp.append(pick)
        uu, vv = (g.ravel() for g in position_grid((h, w)))
        all_pix = np.concatenate(pix + fp)
        dd = np.concatenate([b, *fd])
        target = np.concatenate([a, np.zeros((dd.shape[0] - a.shape[0], 3))])
        poly, rms = fit_poly(dd, uu[all_pix], vv[all_pix], target, degree, position_degree)
    cal = Calibration(
        light_matrix=s,
        mm_per_px=mm_per_px,
        image_size=(w, h),
        gain_poly=gain_poly,
        residual=rms,
        poly=poly,
        meta={
            "source": "ball presses",
            "model": model,
            "ball_radius_mm": ball_radius_mm,
            "inner_fraction": inner_fraction,
            "frames": len(frames),
            "pixels": int(a.shape[0]),
            "circles_px": [list(map(float, c)) for c in used_circles],
            "circles_given": circles is not None,
        },
    )
    if fit_contact:
        truths = [np.hypot(xx - c[0], yy - c[1]) <= c[2] for c in used_circles]
        cal.contact_level, cal.meta["contact_fit_iou"] = fit_contact_level(cal, frames, background, truths)
    return cal
