"""Shared simulated ball presses (built once per session: the simulator is the slow part)."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.tactile_sim import (
    LambertianOptics,
    SimConfig,
    sample_lambertian_params,
    shapes,
    simulate_from_penetration,
)

BALL_RADIUS_MM = 3.0


@pytest.fixture(scope="session")
def ball_presses() -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Six presses of a 3 mm ball on a randomised sensor: (frames, background, true light matrix)."""
    rng = np.random.default_rng(7)
    params = sample_lambertian_params(rng, 1.0)
    optics = LambertianOptics(params)
    frames, bg = [], None
    for _ in range(6):
        centre = (rng.uniform(-5, 5), rng.uniform(-3, 3))
        pen = shapes.sphere_cap(BALL_RADIUS_MM, rng.uniform(0.5, 0.9), centre)
        s = simulate_from_penetration(pen, rng, SimConfig(), optics=optics)
        frames.append(s.rgb)
        bg = s.background
    return frames, bg, optics.light_matrix
