"""Sensor calibration: the light matrix S of I/B - 1 = S (n - e_z), fitted from ball presses.

A ball of known radius pressed into the gel gives known normals inside its contact circle:
n = (x - cx, y - cy, sqrt(R^2 - r^2)) / R (mm, image frame).  Each pixel then gives three linear
equations in the nine entries of S; their least-squares solution is the calibration.  An
optional quadratic per-channel gain g_c(x, y) absorbs illumination non-uniformity the
background ratio does not cancel (e.g. colour crosstalk between LEDs with different fall-off).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy import ndimage

from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.imageio import as_rgb_float
from reassembly.tactile.masks import edge_mask, threshold_contact

CALIBRATION_VERSION = 1
DEFAULT_CALIBRATION_FILE = "default_calibration.json"


@dataclass
class Calibration:
    light_matrix: np.ndarray  # (3, 3), rows = camera R, G, B
    mm_per_px: float
    image_size: tuple[int, int] | None = None  # (W, H) it was fitted at
    gain_poly: np.ndarray | None = None  # (3, 6) coefficients of [1, u, v, u^2, uv, v^2], u, v in [-1, 1]
    residual: float | None = None  # RMS of the fit, in units of I/B - 1
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.light_matrix = np.asarray(self.light_matrix, dtype=np.float64)
        if self.light_matrix.shape != (3, 3) or not np.isfinite(self.light_matrix).all():
            raise TactileInputError(
                f"Calibration.light_matrix: expected finite (3, 3), got {self.light_matrix.shape}"
            )
        if not self.mm_per_px > 0:
            raise TactileInputError(f"Calibration.mm_per_px: must be > 0, got {self.mm_per_px}")
        if self.gain_poly is not None:
            self.gain_poly = np.asarray(self.gain_poly, dtype=np.float64)
            if self.gain_poly.shape != (3, 6):
                raise TactileInputError(f"Calibration.gain_poly: expected (3, 6), got {self.gain_poly.shape}")

    def gain(self, shape: tuple[int, int]) -> np.ndarray | None:
        """Per-pixel gain (H, W, 3) from ``gain_poly``, or None."""
        if self.gain_poly is None:
            return None
        return _poly_basis(shape) @ self.gain_poly.T

    def to_dict(self) -> dict:
        return {
            "version": CALIBRATION_VERSION,
            "light_matrix": self.light_matrix.tolist(),
            "mm_per_px": float(self.mm_per_px),
            "image_size": list(self.image_size) if self.image_size else None,
            "gain_poly": None if self.gain_poly is None else self.gain_poly.tolist(),
            "residual": self.residual,
            "meta": self.meta,
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, d: dict, source: str = "calibration") -> Calibration:
        for key in ("light_matrix", "mm_per_px"):
            if key not in d:
                raise TactileInputError(f"{source}: missing field '{key}'")
        size = d.get("image_size")
        return cls(
            light_matrix=np.asarray(d["light_matrix"], dtype=np.float64),
            mm_per_px=float(d["mm_per_px"]),
            image_size=tuple(size) if size else None,
            gain_poly=None if d.get("gain_poly") is None else np.asarray(d["gain_poly"]),
            residual=d.get("residual"),
            meta=d.get("meta", {}),
        )

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise TactileInputError(f"{path}: no such calibration file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise TactileInputError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(d, dict):
            raise TactileInputError(f"{path}: expected a JSON object")
        try:
            return cls.from_dict(d, source=str(path))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, TactileInputError):
                raise TactileInputError(f"{path}: {exc}") from None
            raise TactileInputError(f"{path}: bad calibration field ({exc})") from None


def default_calibration() -> Calibration:
    """The calibration shipped with the package; it matches the simulator's nominal sensor."""
    text = resources.files("reassembly.tactile").joinpath(DEFAULT_CALIBRATION_FILE).read_text()
    return Calibration.from_dict(json.loads(text), source=DEFAULT_CALIBRATION_FILE)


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


def calibrate_from_ball_presses(
    frames: list[np.ndarray],
    background: np.ndarray,
    ball_radius_mm: float,
    mm_per_px: float,
    inner_fraction: float = 0.6,
    fit_gain: bool = False,
    threshold: float | None = None,
) -> Calibration:
    """Fit S (and optionally a quadratic gain) from frames of a ball pressed into the gel.

    Only pixels within ``inner_fraction`` of each detected contact radius are used: at the rim
    the gel cannot follow the ball, so the known-normal model does not hold there.
    """
    if not frames:
        raise TactileInputError("frames: need at least one ball-press frame")
    if not ball_radius_mm > 0:
        raise TactileInputError(f"ball_radius_mm: must be > 0, got {ball_radius_mm}")
    if not mm_per_px > 0:
        raise TactileInputError(f"mm_per_px: must be > 0, got {mm_per_px}")
    bg = as_rgb_float(background, "background")
    rows_a, rows_b, pix, circles = [], [], [], []
    for i, frame in enumerate(frames):
        f = as_rgb_float(frame, f"frames[{i}]")
        if f.shape != bg.shape:
            raise TactileInputError(f"frames[{i}]: shape {f.shape} does not match background {bg.shape}")
        diff = f / np.maximum(bg, 2.0 / 255.0) - 1.0
        try:
            circle = detect_contact_circle(diff, threshold)
        except TactileInputError as exc:
            raise TactileInputError(f"frames[{i}]: {exc}") from None
        circles.append(circle)
        n, valid = ball_normals(bg.shape[:2], circle, ball_radius_mm, mm_per_px)
        yy, xx = np.mgrid[0 : bg.shape[0], 0 : bg.shape[1]]
        use = valid & (np.hypot(xx - circle[0], yy - circle[1]) < inner_fraction * circle[2])
        if use.sum() < 10:
            raise TactileInputError(f"frames[{i}]: contact circle too small ({circle[2]:.1f} px)")
        rows_a.append(n[use] - np.array([0.0, 0.0, 1.0]))
        rows_b.append(diff[use])
        pix.append(np.flatnonzero(use.ravel()))
    a = np.concatenate(rows_a)
    b = np.concatenate(rows_b)
    st, *_ = np.linalg.lstsq(a, b, rcond=None)
    s = st.T
    gain_poly = None
    if fit_gain:
        basis = _poly_basis(bg.shape[:2]).reshape(-1, 6)[np.concatenate(pix)]
        pred = a @ s.T
        gain_poly = np.zeros((3, 6))
        for c in range(3):
            gain_poly[c], *_ = np.linalg.lstsq(basis * pred[:, c : c + 1], b[:, c], rcond=None)
        # Refit S on the gain-corrected data so the two factors stay consistent.
        g = basis @ gain_poly.T
        st, *_ = np.linalg.lstsq(a, b / g, rcond=None)
        s = st.T
        resid = b - g * (a @ s.T)
    else:
        resid = b - a @ s.T
    rms = float(np.sqrt(np.mean(resid**2)))
    return Calibration(
        light_matrix=s,
        mm_per_px=mm_per_px,
        image_size=(bg.shape[1], bg.shape[0]),
        gain_poly=gain_poly,
        residual=rms,
        meta={
            "source": "ball presses",
            "ball_radius_mm": ball_radius_mm,
            "frames": len(frames),
            "pixels": int(a.shape[0]),
            "circles_px": [list(map(float, c)) for c in circles],
        },
    )
