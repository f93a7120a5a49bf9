"""``hardware.demo.placeable_records``: pieces with a mate on the table, per object (the demo's fair count)."""
from __future__ import annotations

from itertools import combinations
from types import SimpleNamespace

import numpy as np

from hardware.demo import placeable_records
from simworld.scenes import break_object, true_neighbours


def test_only_pieces_with_a_mate_on_the_table_count() -> None:
    obj = break_object("pane_p", "pane", "glass", np.random.default_rng(3), "complete", 0.25, (5, 5))
    frags = obj.fragments
    rec = [SimpleNamespace(frag=f) for f in frags]
    assert placeable_records(rec) == len(frags) - 1  # a complete break is one connected group
    mates = set(true_neighbours(frags))
    strangers = [(a, b) for a, b in combinations(sorted(f.id for f in frags), 2) if (a, b) not in mates]
    by_id = {f.id: f for f in frags}
    assert strangers, "the fixture needs two pieces that share no break"
    a, b = strangers[0]
    # Negative control: two pieces whose mates are all off the table; neither can be placed.
    assert placeable_records([SimpleNamespace(frag=by_id[a]), SimpleNamespace(frag=by_id[b])]) == 0
    a, b = sorted(mates)[0]
    assert placeable_records([SimpleNamespace(frag=by_id[a]), SimpleNamespace(frag=by_id[b])]) == 1
