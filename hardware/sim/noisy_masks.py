"""The oracle segmenter with segmentation-like mask errors (the demo's ``--mask-noise-mm``).

Each true instance mask's boundary is moved in and out by a smooth random field of standard deviation
``amplitude_mm`` (``simworld.scenes.degrade_mask``: exp5's noise model, 12 px correlation
length), converted to camera pixels at the table; where two degraded masks overlap the later instance
keeps the pixel. Seeded, so a demo run is reproducible; labelled as what it is in every output.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.sim.oracle import OracleSegmenter

NOISY_NOTE = ("ORACLE segmenter with mask noise: ground-truth instance masks degraded by smooth boundary noise "
              "of {mm} mm ({px:.2f} px at the table), not a model")


def degraded_instances(instances: np.ndarray, amplitude_px: float, rng: np.random.Generator) -> np.ndarray:
    """The instance map with every instance's mask degraded (0 stays background)."""
    from simworld.scenes import degrade_mask

    if not (np.isfinite(amplitude_px) and amplitude_px >= 0):
        raise ValueError(f"degraded_instances.amplitude_px: must be a finite number >= 0, got {amplitude_px!r}")
    out = np.zeros_like(instances)
    for k in np.unique(instances):
        if k == 0:
            continue
        m = degrade_mask(instances == k, rng, amplitude_px) if amplitude_px > 0 else instances == k
        out[m] = k
    return out


@dataclass
class NoisyOracleSegmenter:
    """``OracleSegmenter`` over a degraded copy of the instance map (same call signature)."""

    inner: OracleSegmenter
    amplitude_mm: float
    amplitude_px: float
    kind: str = "oracle+noise"

    @classmethod
    def build(cls, oracle: OracleSegmenter, amplitude_mm: float, mm_per_px: float,
              rng: np.random.Generator) -> NoisyOracleSegmenter:
        if not (np.isfinite(amplitude_mm) and amplitude_mm >= 0):
            raise ValueError(f"--mask-noise-mm: must be a finite number >= 0, got {amplitude_mm!r}")
        px = amplitude_mm / mm_per_px
        return cls(OracleSegmenter(degraded_instances(oracle.instances, px, rng), oracle.min_area), amplitude_mm, px)

    @property
    def note(self) -> str:
        return NOISY_NOTE.format(mm=self.amplitude_mm, px=self.amplitude_px)

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Any]]:
        return self.inner(rgb)
