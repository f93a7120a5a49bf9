"""Same seed, same fragments: fracture output pinned to what commit 4b86c1f produced.

The fracture speed-up (issue 17, target 2) must not change any generated cell: seeded datasets
and the reassembly benchmarks depend on the exact geometry. data/fracture_pins.json holds, per
case, every kept fragment's volume, fractured / intact face counts, shape class and OBB extents,
the dropped count and the next draw of the generator (so the generator is consumed the same way),
all recorded from the code before the change.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from datagen.geometry.fracture import FractureConfig, fracture_object
from datagen.geometry.objects import make_object

PINS = json.loads((Path(__file__).parent / "data" / "fracture_pins.json").read_text())["cases"]
PIPELINE = {"seed_noise": 0.15, "margin": 0.0002, "jagged_amplitude": 0.0008, "jagged_resolution": 0.004}
# name -> (config, fracture seed); objects are make_object(kind, default_rng(1)).
CONFIGS: dict[str, tuple[dict, int]] = {
    "planar8": ({"seed_count": (8, 8), "jagged_amplitude": 0.0}, 2),
    "jagged8": ({"seed_count": (8, 8), "jagged_amplitude": 0.0008}, 2),
    "pipe": ({"seed_count": (5, 9), **PIPELINE}, 3),
    "partial": ({"mode": "partial", **PIPELINE}, 4),
    "recursion": ({"seed_count": (4, 4), "recursion": 1, "recursion_fraction": 0.5, "jagged_amplitude": 0.0008}, 3),
    "planar20": ({"seed_count": (20, 20), "jagged_amplitude": 0.0}, 2),
    "jagged20": ({"seed_count": (20, 20), "jagged_amplitude": 0.0008}, 2),
}
SLOW = {"pane/jagged20", "bottle/jagged20", "dish/planar20", "bowl/pipe", "wine_glass/jagged8"}


@cache
def _run(case: str) -> tuple[object, float]:
    kind, name = case.split("/")
    kwargs, seed = CONFIGS[name]
    rng = np.random.default_rng(seed)
    res = fracture_object(make_object(kind, np.random.default_rng(1)), FractureConfig(**kwargs), rng)
    return res, float(rng.random())


@pytest.mark.parametrize(
    "case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in PINS])
def test_fragments_match_the_recorded_ones(case: str) -> None:
    pin = PINS[case]
    res, next_draw = _run(case)
    assert res.seed_count == pin["seed_count"]
    assert [i for i, _ in res.dropped] == pin["dropped"]
    assert next_draw == pin["next_rng"], "the generator was consumed differently"
    assert len(res.fragments) == len(pin["fragments"])
    for frag, (volume, n_fractured, n_intact, shape_class, extents) in zip(res.fragments, pin["fragments"],
                                                                          strict=True):
        assert frag.volume == pytest.approx(volume, rel=1e-6)
        assert int(frag.fractured_faces.sum()) == n_fractured
        assert int((~frag.fractured_faces).sum()) == n_intact
        assert frag.shape_class == shape_class
        assert frag.extents == pytest.approx(extents, rel=1e-6)
