"""Same seed, same frames; the seed of a frame depends only on (seed, fragment id, contact index)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.tactile_dataset import frame_seed, plan_seed, run
from datagen.tactile_io import list_tactile_frames, read_tactile_frame
from tests.tactile_dataset.conftest import make_cfg


def test_seeds_are_stable_and_distinct() -> None:
    assert frame_seed(0, "000000_o0_f00", 3) == frame_seed(0, "000000_o0_f00", 3)
    seeds = {frame_seed(s, f, k) for s in (0, 1) for f in ("a_c", "b_c") for k in range(5)}
    assert len(seeds) == 20
    assert plan_seed(0, "x") != frame_seed(0, "x", 0)


def _frames(root: Path) -> list[tuple]:
    return [read_tactile_frame(root, f) for f in list_tactile_frames(root)]


def test_same_seed_same_frames(visual_dataset: Path, tmp_path: Path) -> None:
    kw = {"limit_fragments": 2, "max_frames_per_fragment": 3, "finalize": False}
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    run(make_cfg(visual_dataset, a, **kw))
    run(make_cfg(visual_dataset, b, workers=2, **kw))  # parallel workers give the same frames
    run(make_cfg(visual_dataset, c, seed=5, **kw))
    assert list_tactile_frames(a) == list_tactile_frames(b) == list_tactile_frames(c)
    for fa, fb, fc in zip(_frames(a), _frames(b), _frames(c), strict=True):
        for x, y in zip(fa[:5], fb[:5], strict=True):
            assert np.array_equal(x, y)
        assert fa[5]["contact"] == fb[5]["contact"] and fa[5]["seed"] == fb[5]["seed"]
        assert not np.array_equal(fa[0], fc[0])
        assert fa[5]["contact"]["point_m"] != fc[5]["contact"]["point_m"]
