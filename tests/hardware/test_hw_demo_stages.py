"""`make demo`'s four stages (index with edge sampling, scatter, find + identify, reassemble on the stored
data) on the toy scene, and the pieces they are built from: one-to-one identification, the noisy oracle
masks, the demo's refusal of bad options."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def asym_toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three wedges cut from an apex off the disc centre (a wedge cut at the centre is mirror-symmetric:
    its outline cannot say which face is up)."""
    from hardware.sim.scene_builder import write_toy_dataset

    return write_toy_dataset(tmp_path_factory.mktemp("asym"), np.random.default_rng(7), n_fragments=3,
                             apex=(0.009, -0.006))


@pytest.mark.slow
def test_demo_four_stages_on_the_toy_scene(asym_toy: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import cv2

    from hardware.demo import main
    from reassembly.face_store import FaceStore

    out = tmp_path / "demo"
    assert main(["--dataset", str(asym_toy), "--out", str(out), "--seed", "0", "--oracle", "-q"]) == 0
    text = capsys.readouterr().out
    assert "stage 1 index:" in text and "plan: STORED" in text and "matching alone" in text
    r = json.loads((out / "report.json").read_text())
    # Stage 1: every fragment indexed, its broken outline covered, grasps and rig time logged.
    ix = r["index"]
    assert len(ix["fragments"]) == 3 and ix["min_coverage"] >= 0.8 and ix["grasps"] >= 3 and ix["rig_seconds"] > 0
    assert set(r["stages"]) == {"1_index", "2_scatter", "3_find_identify", "4_reassemble_place"}
    with FaceStore(out / "rig" / "fragments.sqlite") as fs:
        assert len(fs.ids()) == 3 and all(len(fs.patches(i)) >= 2 for i in fs.ids())
    # Stage 3: each piece identified; stage 4 planned on the stored records.
    plan = next(json.loads(p.read_text()) for p in (out / "rig" / "steps").glob("*_plan.json"))["result"]
    assert plan["planner"] == "stored" and set(plan["identified"].values()) == {"match"}
    assert all(a["icp_rms_mm"] < 1.0 for a in plan["alignment"].values())
    # Matching between the stored records is right; the placements on the table land within a few mm
    # (the toy's camera is 0.64 mm/px: the alignment of each piece to its record costs some of it).
    mi = r["matching_in_index_frame"]
    assert mi["expected"] == 2 and mi["within_1mm_2deg"] == 2
    # Every scored record pair is graded by the truth: the toy's wedges all meet at the apex and share
    # their cuts pairwise, and the matched pairs are right.
    pm = r["pairs"]
    assert len(pm["per_pair"]) == 3 and pm["mates"] >= 2 and pm["mates_right"] >= 2
    assert all(row["grade"] in ("mate", "near", "stranger") for row in pm["per_pair"])
    assert "pair scores:" in text
    p = r["placement"]
    assert p["placed"] == 2 and p["max_translation_mm"] < 3.0 and p["max_rotation_deg"] < 2.0
    # Each piece found from its record against the truth: every detection has a row, each within what
    # a 0.64 mm/px camera allows (a wrong record or a mirrored fit would be tens of mm off).
    al = r["alignment"]
    assert al["n"] == 3 and all(0.0 <= a["rms_mm"] < 1.5 and a["rotation_deg"] < 2.0 for a in al["per_fragment"])
    assert "finding each piece from its record" in text
    # The picture carries the touched-arcs panel under the camera / assembly views.
    assert cv2.imread(str(out / "report.png")).shape[0] > 480


def test_identities_are_assigned_one_to_one() -> None:
    """Two pieces whose best candidate is the same record do not both take it: the decisive match keeps
    it and the ambiguous piece takes its best free candidate; a piece with no candidate stays out."""
    from hardware.detection import Detection
    from hardware.planners import StoredDataPlanner

    dets = [Detection(i, np.zeros((2, 2), bool), np.zeros((2, 2)), (0.0, 0.0), 1) for i in ("d0", "d1", "d2")]
    ids = {"d0": {"status": "match", "id": "r1", "score": 0.9, "candidates": [{"id": "r1", "score": 0.9}]},
           "d1": {"status": "inserted", "query": "ambiguous",
                  "candidates": [{"id": "r1", "score": 0.95}, {"id": "r2", "score": 0.8}]},
           "d2": {"status": "inserted", "query": "unknown", "candidates": []}}
    by_record, how = StoredDataPlanner.assign(dets, ids)
    assert by_record == {"r1": ("d0", 0.9), "r2": ("d1", 0.8)}
    assert how == {"d0": "match", "d1": "assigned (retrieval was not decisive)"}


def test_noisy_oracle_masks_move_the_boundary_only(toy_dataset: Path) -> None:
    from hardware.sim.noisy_masks import NoisyOracleSegmenter, degraded_instances
    from hardware.sim.oracle import OracleSegmenter

    oracle = OracleSegmenter.from_dataset(toy_dataset, "000000")
    inst = oracle.instances
    assert (degraded_instances(inst, 0.0, np.random.default_rng(0)) == inst).all()
    noisy = NoisyOracleSegmenter.build(oracle, 0.75, 0.5, np.random.default_rng(0))
    d = noisy.inner.instances
    assert set(np.unique(d)) == set(np.unique(inst))
    changed = (d != inst).mean()
    assert 0 < changed < 0.05  # a boundary band, not the masks
    for k in np.unique(inst)[1:]:
        a, b = inst == k, d == k
        assert (a & b).sum() / (a | b).sum() > 0.8
    assert "mask noise" in noisy.note and noisy.kind == "oracle+noise"
    with pytest.raises(ValueError, match="--mask-noise-mm"):
        NoisyOracleSegmenter.build(oracle, -1.0, 0.5, np.random.default_rng(0))


@pytest.mark.parametrize("args, msg", [
    (["--mask-noise-mm", "-1"], "--mask-noise-mm: must be a finite number >= 0"),
    (["--mask-noise-mm", "0.75", "--index-mm-per-px", "0"], "IndexConfig.mm_per_px"),
    (["--match-set", "nope=1"], "--match-set: 'nope=1' is not FIELD=VALUE"),
    (["--match-set", "face_weight=2"], "MatchConfig.face_weight: must lie in [0, 1]"),
    (["--index-press-noise", "-0.1", "1"], "FacePressConfig.pose_noise_mm"),
])
def test_demo_refuses_bad_noise_and_scale(toy_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                          args: list[str], msg: str) -> None:
    from hardware.demo import main

    out = tmp_path / "demo"
    # --oracle: the refusals under test, not whatever models/ this checkout holds
    assert main(["--dataset", str(toy_dataset), "--out", str(out), "--oracle", "-q", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and msg in err and "\n" not in err
    assert not (out / "rig" / "fragments.sqlite").exists()  # refused before anything was indexed


def test_fracture_face_relief_belongs_to_the_scene_not_to_its_folder(toy_dataset: Path, tmp_path: Path) -> None:
    """The same scene copied elsewhere gets the same simulated faces; another relief draw gets other ones.

    Negative control: the seed used until session 14 hashed the folder's path, and differs between the copies."""
    import shutil
    import zlib

    from hardware.sim.indexing import IndexConfig, _relief, relief_seed
    from hardware.sim.scene import SimScene

    copy = tmp_path / "elsewhere" / "scene"
    shutil.copytree(toy_dataset, copy)
    a, b = (SimScene.from_dataset(root, None, np.eye(4)) for root in (toy_dataset, copy))
    obj = next(iter(a.fragments.values())).object_id
    assert a.seed == b.seed is not None
    assert relief_seed(a, obj) == relief_seed(b, obj)
    pts = np.random.default_rng(0).uniform(-0.02, 0.02, (50, 3))
    material = next(iter(a.fragments.values())).material
    assert np.array_equal(_relief(a, obj, material).field(pts), _relief(b, obj, material).field(pts))
    assert not np.allclose(_relief(a, obj, material, 1).field(pts), _relief(a, obj, material).field(pts))
    old = [zlib.crc32(f"{s.root.resolve()}/{obj}".encode()) for s in (a, b)]
    assert old[0] != old[1]
    with pytest.raises(ValueError, match="IndexConfig.relief_draw"):
        IndexConfig(relief_draw=-1)


def test_the_press_pose_error_is_the_sims_and_the_fusions() -> None:
    """--index-press-noise sets the simulated presses' pose error, and the outline fusion weighs the presses by
    the same figure (the default is the press model's 0.3 mm, as before); the rim is pressed only while the
    index image is worse than a press."""
    from hardware.sim.indexing import IndexConfig
    from simworld.face_presses import FacePressConfig

    assert IndexConfig().touch_sigma_mm == pytest.approx(0.3)
    fine = IndexConfig(mask_noise_mm=0.2, presses=FacePressConfig(pose_noise_mm=0.1, pose_noise_deg=0.3))
    assert fine.touch_sigma_mm == pytest.approx(0.1) and fine.presses_intact()
    assert not IndexConfig(mask_noise_mm=0.2).presses_intact()
    assert IndexConfig(presses=FacePressConfig(pose_noise_mm=0.0)).touch_sigma_mm == pytest.approx(0.05)
