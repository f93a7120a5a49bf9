"""The seeded splits of the three data modules are pinned: same seed, same members (issue 16).

``data/pinned_splits.json`` was written by the three split functions as they were before they shared
``training.datamodules.discovery``, over small in-memory fixtures (no files): segmentation samples,
tactile frames (two per fragment) and material fragments (three per object), for several sizes,
seeds and fractions, and both material groupings.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from core.materials import MATERIALS
from training.datamodules.datasets import Sample, split_samples
from training.datamodules.material import MaterialSample, split_fragments
from training.datamodules.tactile import TactileItem, split_by_fragment
from training.errors import TransFragInputError

PINNED: dict[str, dict[str, Any]] = json.loads((Path(__file__).parent / "data" / "pinned_splits.json").read_text())
SIZES, SEEDS = (2, 3, 10, 23), (0, 1, 1234)
FRACTIONS = ((0.8, 0.1, 0.1), (0.6, 0.2, 0.2), (0.9, 0.1, 0.0))


def seg_samples(n: int) -> list[Sample]:
    return [Sample(Path(f"img/s{i:03d}.png"), Path(f"msk/s{i:03d}.png")) for i in range(n)]


def tactile_items(n_fragments: int, per_fragment: int) -> list[TactileItem]:
    return [TactileItem(Path("r"), f"frag{f:02d}_c{j:03d}", f"frag{f:02d}", MATERIALS[f % 5], "sim")
            for f in range(n_fragments) for j in range(per_fragment)]


def material_samples(n: int) -> list[MaterialSample]:
    return [MaterialSample(f"f{i:03d}", f"o{i // 3:02d}", MATERIALS[(i // 3) % 5]) for i in range(n)]


@pytest.mark.parametrize("n", SIZES)
def test_splits_match_the_pinned_members(n: int) -> None:
    for seed in SEEDS:
        for fr in FRACTIONS:
            key = f"{n}/{seed}/{fr}"
            seg = split_samples(seg_samples(n), fr, seed)
            assert {k: [x.stem for x in v] for k, v in seg.items()} == PINNED["seg"][key], key
            tac = split_by_fragment(tactile_items(n, 2), fr, seed)
            assert {k: [x.frame_id for x in v] for k, v in tac.items()} == PINNED["tac"][key], key
            for group_by in ("fragment", "object"):
                mat = split_fragments(material_samples(n * 3), fr, seed, group_by)
                want = PINNED["mat"][f"{key}/{group_by}"]
                assert {k: [x.fragment_id for x in v] for k, v in mat.items()} == want, (key, group_by)


def test_split_files_are_read_alike(tmp_path: Path) -> None:
    """One split-file reader: ids by split, unknown ids and ids in two splits refused in one line."""
    spec = tmp_path / "split.json"
    spec.write_text(json.dumps({"train": ["frag00", "frag01"], "val": ["frag02"]}))
    out = split_by_fragment(tactile_items(3, 2), split_file=spec)
    assert [it.frame_id for it in out["val"]] == ["frag02_c000", "frag02_c001"] and out["test"] == []
    spec.write_text(json.dumps({"train": ["s000"], "val": ["s000"]}))
    with pytest.raises(TransFragInputError, match="stems in two splits"):
        split_samples(seg_samples(3), split_file=spec)
    spec.write_text("{not json")
    with pytest.raises(TransFragInputError, match="cannot read JSON"):
        split_fragments(material_samples(3), split_file=spec)
