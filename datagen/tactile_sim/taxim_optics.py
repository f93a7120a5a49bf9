"""Optional optics backend: the measured GelSight Mini look-up tables of the MIT ``taxim`` package.

taxim (``pip install taxim``) ships, for a real Mini, a background frame and per-channel
polynomial tables indexed by slope magnitude and direction, each entry a quadratic in pixel
position.  Its renderers need torch or jax; the tables themselves are plain ``.npz`` files, so
this module reads them with numpy only and evaluates them itself (our own code; nothing of
taxim is imported or copied).  Table layout as documented by taxim's loader: 125 x 125 bins,
slope magnitude arctan|grad| in [0, pi/2], direction atan2 in [-pi, pi], features
[x^2, y^2, xy, x, y, 1] in native 640 x 480 pixel units, values in 0..255, R and B tables swapped.

Deviation: the flat-gel table entry is subtracted so an undeformed gel renders exactly the
background frame (the ratio normalisation downstream relies on that).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from datagen.tactile_sim.sensor import MINI, SensorSpec


def find_taxim_calibration(name: str = "gelsight_mini") -> Path | None:
    """Taxim's calibration folder for ``name``: the installed package's (not imported), else the cached copy."""
    spec = importlib.util.find_spec("taxim")
    if spec is not None and spec.submodule_search_locations:
        folder = Path(next(iter(spec.submodule_search_locations))) / "calib" / name
        if (folder / "polycalib.npz").is_file():
            return folder
    if name == "gelsight_mini":
        # The fetch-and-cache copy of the same files (reassembly.tactile.taxim_data; never downloads here).
        from core.tactile import taxim_cache_dir

        folder = taxim_cache_dir()
        if (folder / "polycalib.npz").is_file() and (folder / "dataPack.npz").is_file():
            return folder
    return None


@dataclass
class TaximTableOptics:
    """Measured-table optics of a real GelSight Mini, resampled to the sensor's resolution."""

    calib_dir: Path | None = None
    sensor: SensorSpec = MINI
    native_size: tuple[int, int] = field(default=(480, 640))  # (H, W) the tables were fitted at

    def __post_init__(self) -> None:
        folder = Path(self.calib_dir) if self.calib_dir is not None else find_taxim_calibration()
        if folder is None or not (folder / "polycalib.npz").is_file():
            raise FileNotFoundError(
                "TaximTableOptics.calib_dir: no taxim calibration found (pip install taxim)"
            )
        poly = np.load(folder / "polycalib.npz")
        self._tables = np.stack([poly["grad_b"], poly["grad_g"], poly["grad_r"]]) / 255.0  # (3, B, B, 6)
        self._bins = int(poly["bins"])
        f0 = np.load(folder / "dataPack.npz")["f0"]  # BGR uint8 at native size
        h, w = self.sensor.shape
        self._background = (
            cv2.resize(f0[..., ::-1], (w, h), interpolation=cv2.INTER_AREA).astype(np.float64) / 255
        )
        nh, nw = self.native_size
        yy, xx = np.meshgrid(np.linspace(0, nh, h + 1)[:-1], np.linspace(0, nw, w + 1)[:-1], indexing="ij")
        self._features = np.stack([xx * xx, yy * yy, xx * yy, xx, yy, np.ones_like(xx)], axis=-1)
        self._flat = self._lookup(np.zeros((h, w, 2)))

    def _lookup(self, gradient: np.ndarray, window: tuple[slice, slice] | None = None) -> np.ndarray:
        gx, gy = gradient[..., 0], gradient[..., 1]
        mag = np.arctan(np.hypot(gx, gy))
        # Direction binning checked against the real recordings (benchmarks/bench_tactile_real.py): of the
        # eight sign/axis/R-B conventions, atan2(dH/dy, dH/dx) of our into-gel height with this channel
        # order fits the calibration-half presses best (mean residual 0.075 in I/B - 1, against 0.209 for
        # the atan2(-dH/dy, -dH/dx) this module used before, which was worse than predicting no change).
        direction = np.arctan2(gy, gx)
        i_mag = np.clip((mag / (0.5 * np.pi / (self._bins - 1))).astype(np.int64), 0, self._bins - 1)
        i_dir = np.clip(
            ((direction + np.pi) / (2 * np.pi / (self._bins - 1))).astype(np.int64), 0, self._bins - 1
        )
        coeff = self._tables[:, i_mag, i_dir]  # (3, H, W, 6)
        feats = self._features if window is None else self._features[window]
        return np.einsum("chwf,hwf->hwc", coeff, feats)

    def background(self) -> np.ndarray:
        return self._background.copy()

    def render(self, gradient: np.ndarray) -> np.ndarray:
        return np.clip(
            self._background + self._lookup(np.asarray(gradient, dtype=np.float64)) - self._flat, 0, 1
        )

    def ratio(self, gradient: np.ndarray, window: tuple[slice, slice] | None = None) -> np.ndarray:
        """D = I/B - 1 of ``gradient``, unclipped; ``gradient`` may cover only ``window`` (rows, cols) of the frame.

        The pipeline's own space (``normalised_difference``); a window renders one press without
        evaluating the tables over the whole frame (ball-press training data, ``ball_press.py``).
        """
        g = np.asarray(gradient, dtype=np.float64)
        win = window if window is not None else (slice(None), slice(None))
        bg = self._background[win]
        return (self._lookup(g, window) - self._flat[win]) / np.maximum(bg, 1e-6)
