"""exp6 with the fracture-face term: side presses made at indexing go into the database file
(reassembly.face_store), the assembly reads them back, and retrieval answers as without them."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from reassembly.database import FragmentDB
from reassembly.face_store import FaceStore
from simworld.face_presses import FacePressConfig
from simworld.scenes import break_object, replace_on_table

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _load():
    sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location("bench_exp6_mixed", BENCH / "bench_exp6_mixed.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_faces_stored_read_back_and_used_retrieval_unchanged(tmp_path: Path) -> None:
    ex = _load()
    # One small pane in 4 pieces keeps the presses cheap; the simulator's height (no reconstruction)
    # and no retouch pass make it faster still without changing what is stored or read back.
    obj = break_object("GL", "pane", "glass", np.random.default_rng(11), "complete", 0.25, (2, 2),
                       ranges={"pane": {"width": (0.05, 0.05), "depth": (0.04, 0.04)}})
    frags = {f.id: f for f in obj.fragments}
    srng = np.random.default_rng([6, 1])
    scene = [replace_on_table(f, srng) for f in frags.values()]
    cfg = FacePressConfig(reconstruct=False, retouch_passes=0)

    plain = FragmentDB(tmp_path / "plain.sqlite")
    ex.insert(plain, list(frags.values()))
    with_faces_path = tmp_path / "faces.sqlite"
    db = FragmentDB(with_faces_path)
    ex.insert(db, list(frags.values()))
    reports = ex.index_faces(with_faces_path, frags, seed=6, cfg=cfg)
    assert sorted(reports) == sorted(frags)
    assert all(0.0 <= r["measured_coverage"] <= 1.0 for r in reports.values())

    with FaceStore(with_faces_path) as fs:
        assert fs.ids() == sorted(frags)
        prof = fs.profile(sorted(frags)[0])
        assert prof is not None and prof.broken.any() and prof.touched.any()
    faces = ex.load_faces(with_faces_path, sorted(frags))
    assert sum(len(v) for v in faces.values()) == sum(r["frames"] for r in reports.values()) > 0

    # Retrieval never reads the faces: the same answers from the database with and without them.
    def answers(d: FragmentDB) -> list[dict]:
        rows = ex.identify_all(d, scene, frags, np.random.default_rng([6, 3]), 0.95)
        return [{k: v for k, v in r.items() if k != "query_ms"} for r in rows]

    assert answers(db) == answers(plain)

    rows = ex.identify_all(db, scene, frags, np.random.default_rng([6, 3]), 0.95)
    vis = {i: ex.vision_contour(f) for i, f in frags.items()}
    cont, use = {i: v[0] for i, v in vis.items()}, {i: v[1] for i, v in vis.items()}
    out = ex.assemble(rows, frags, cont, use, None, faces)
    assert out["n_with_faces"] == len(frags)
    assert out["true_pairs"] >= 1 and 0.0 <= out["true_pairs_correct_transform"] <= 1.0
    assert out["placed_pieces"].endswith(f"of {len(frags)}")
    # One object: no bootstrap over objects is possible.
    assert out["placed_ci95_bootstrap_objects"] is None
    # Same seed, same presses: indexing is reproducible.
    again = tmp_path / "again.sqlite"
    ex.insert(FragmentDB(again), list(frags.values()))
    ex.index_faces(again, frags, seed=6, cfg=cfg)
    f2 = ex.load_faces(again, sorted(frags))
    k = sorted(frags)[0]
    assert len(f2[k]) == len(faces[k]) and np.array_equal(f2[k][0].relief, faces[k][0].relief, equal_nan=True)


def test_placed_ci_bootstraps_over_objects() -> None:
    ex = _load()
    ci = ex.bootstrap_share({"A": (5, 5), "B": (0, 5)}, np.random.default_rng(0))
    assert ci is not None and ci[0] == 0.0 and ci[1] == 1.0
    assert ex.bootstrap_share({"A": (3, 4)}, np.random.default_rng(0)) is None


def test_classifier_card_confusion_drives_the_fallback(tmp_path: Path) -> None:
    """--classifier-card: answers follow the trained classifier's held-out confusion row of the true class."""
    import json

    from core.materials import MATERIALS

    ex = _load()
    n = len(MATERIALS)
    cm = np.eye(n, dtype=int) * 4
    cm[MATERIALS.index("acrylic")] = 0
    cm[MATERIALS.index("acrylic"), MATERIALS.index("plastic")] = 3  # acrylic always taken for plastic
    cm[MATERIALS.index("glass")] = 0  # no glass in the test split: nothing measured
    card_path = tmp_path / "card.json"
    card_path.write_text(json.dumps({"held_out": {"confusion": cm.tolist(), "class_names": list(MATERIALS),
                                                  "accuracy": 0.8, "label": None}}))
    card = ex.card_confusion(card_path)
    assert card["rows_without_support"] == ["glass"] and card["held_out_accuracy"] == 0.8
    rng = np.random.default_rng(0)
    assert {ex.material_answer("acrylic", rng, 0.95, card) for _ in range(30)} == {"plastic"}
    assert {ex.material_answer("plastic", rng, 0.95, card) for _ in range(30)} == {"plastic"}
    assert len({ex.material_answer("glass", rng, 0.95, card) for _ in range(60)}) > 2  # uniform: unmeasured
    # without a card, the fixed-accuracy oracle as before (negative control: acrylic is mostly right)
    oracle = [ex.material_answer("acrylic", np.random.default_rng(i), 0.95, None) for i in range(40)]
    assert oracle.count("acrylic") >= 34
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(SystemExit, match="not a material model card"):
        ex.card_confusion(bad)
