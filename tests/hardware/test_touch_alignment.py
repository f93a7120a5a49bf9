"""The stored-data planner's touch alignment (hardware.touch_alignment) on constructed outlines, and the
index stage's intact-rim presses (hardware.sim.indexing, ``press_intact``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hardware.touch_alignment import TouchAlignConfig, _rigid, refine_with_touches
from reassembly.geometry import apply_transform


def _jagged(rng: np.random.Generator, n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 30 + 3 * np.sin(5 * t) + rng.normal(0, 0.3, n)
    return np.c_[r * np.cos(t), r * np.sin(t)] + [100.0, -400.0], t


def _error_at_centre(correction: np.ndarray, truth: np.ndarray, outline: np.ndarray) -> float:
    c = outline.mean(axis=0)[None]
    return float(np.linalg.norm(apply_transform(correction, c) - apply_transform(truth, c)))


def test_touches_pull_the_camera_fit_onto_the_piece() -> None:
    """Two presses on opposite sides of a piece whose camera fit is 0.5 mm / 0.5 deg off: the refined fit
    is closer to the truth than the camera's (the negative control: no touches leave it where it was)."""
    rng = np.random.default_rng(0)
    outline, t = _jagged(rng)
    truth = _rigid(0.4, -0.3, np.radians(0.5), outline.mean(axis=0))
    lying = apply_transform(truth, outline)
    presses = [lying[np.abs(np.angle(np.exp(1j * (t - a)))) < np.radians(12)] for a in (0.0, np.pi, np.pi / 2)]
    cfg = TouchAlignConfig(grasp_sigma_mm=0.05, record_sigma_mm=0.05)
    res = refine_with_touches(outline, presses, cfg, camera_sigma_mm=0.5)
    assert res.applied and res.presses_used == 3
    before = _error_at_centre(np.eye(3), truth, outline)
    assert before > 0.45 and _error_at_centre(res.correction, truth, outline) < 0.15
    assert res.rms_after_mm < res.rms_before_mm
    control = refine_with_touches(outline, [], cfg)
    assert not control.applied and np.allclose(control.correction, np.eye(3)) and control.reason == "no touch points"


def test_a_press_on_an_uncertain_record_arc_pulls_less() -> None:
    """The record is 1 mm off where one press landed and says so (its per-point sigma): that press moves the
    fit less than when the record claims to be exact there."""
    rng = np.random.default_rng(1)
    outline, t = _jagged(rng)
    arc = np.abs(np.angle(np.exp(1j * t))) < np.radians(12)
    normal = outline[arc] - outline.mean(axis=0)
    wrong = outline.copy()
    wrong[arc] += normal / np.linalg.norm(normal, axis=1, keepdims=True) * 1.0  # the record bulges 1 mm here
    presses = [outline[arc], outline[np.abs(np.angle(np.exp(1j * (t - np.pi)))) < np.radians(12)]]
    cfg = TouchAlignConfig(grasp_sigma_mm=0.05)
    sure = refine_with_touches(wrong, presses, cfg, outline_sigma_mm=np.full(len(t), 0.05), camera_sigma_mm=0.5)
    sigma = np.where(arc, 1.0, 0.05)
    unsure = refine_with_touches(wrong, presses, cfg, outline_sigma_mm=sigma, camera_sigma_mm=0.5)
    assert _error_at_centre(unsure.correction, np.eye(3), outline) < 0.6 * _error_at_centre(sure.correction,
                                                                                              np.eye(3), outline)


def test_far_touches_and_bad_input_are_refused() -> None:
    rng = np.random.default_rng(2)
    outline, _ = _jagged(rng)
    far = refine_with_touches(outline, [outline[:40] + [5.0, 0.0]], TouchAlignConfig())
    assert not far.applied and "within 2.0 mm" in far.reason
    with pytest.raises(ValueError, match="outline_sigma_mm"):
        refine_with_touches(outline, [outline[:40]], outline_sigma_mm=np.ones(3))
    with pytest.raises(ValueError, match=r"touches\[0\]"):
        refine_with_touches(outline, [np.zeros((4, 3))])
    with pytest.raises(ValueError, match="TouchAlignConfig.gate_mm"):
        TouchAlignConfig(gate_mm=0.0)


@pytest.mark.slow
def test_index_presses_the_rim_without_storing_its_patches(toy_dataset: Path, tmp_path: Path) -> None:
    """``press_intact``: the intact outline is pressed and fused too (its grasps and rig time logged, every
    stored point's sigma smaller there), while the face store keeps the fracture-edge patches only; the
    fracture-edge presses draw the same numbers as without it."""
    from hardware.sim.indexing import IndexConfig, index_scene
    from hardware.sim.scene import SimScene
    from reassembly.face_store import FaceStore

    scene = SimScene.from_dataset(toy_dataset, None, np.eye(4))
    runs = {}
    for rim in (False, True):
        db = tmp_path / f"rim{int(rim)}.sqlite"
        cfg = IndexConfig(mask_noise_mm=0.75, press_intact=rim)
        runs[rim] = index_scene(scene, db, np.random.default_rng(3), cfg)
        with FaceStore(db) as fs:
            runs[rim, "patches"] = {i: len(fs.patches(i)) for i in fs.ids()}
            runs[rim, "sigma"] = {i: np.asarray(fs.profile(i).report["outline_sigma_mm"]) for i in fs.ids()}
    assert runs[False, "patches"] == runs[True, "patches"]
    for off, on in zip(runs[False], runs[True], strict=True):
        assert on.report["intact_grasps"] > 0 and on.report["rig_seconds"] > off.report["rig_seconds"]
        assert "intact_grasps" not in off.report
        assert [p.centre_mm.tolist() for p in on.patches] == [p.centre_mm.tolist() for p in off.patches]
        s_off, s_on = runs[False, "sigma"][off.id], runs[True, "sigma"][on.id]
        intact = ~on.broken
        assert s_on[intact].mean() < s_off[intact].mean()


def test_index_presses_the_rim_only_where_the_image_is_worse_than_a_press() -> None:
    from hardware.sim.indexing import IndexConfig

    assert not IndexConfig().presses_intact()  # exact 0.25 mm/px silhouette: 0.125 mm < a press's 0.3 mm
    assert IndexConfig(mask_noise_mm=0.75).presses_intact()
    assert IndexConfig(mm_per_px=1.0).presses_intact()  # half a 1 mm pixel
    assert not IndexConfig(mask_noise_mm=0.75, press_intact="image").presses_intact()
    assert IndexConfig(press_intact=True).presses_intact()
    with pytest.raises(ValueError, match="IndexConfig.press_intact"):
        IndexConfig(press_intact="sometimes")


@pytest.mark.slow
def test_index_stitching_moves_the_stored_presses_towards_their_true_poses(toy_dataset: Path, tmp_path: Path) -> None:
    """``stitch_presses``: the same presses (same draws), registered to each other where they overlap; the face
    store keeps them so, and their error across the edge (belief - truth) shrinks. Off: stored as posed."""
    from hardware.sim.indexing import IndexConfig, index_scene
    from hardware.sim.scene import SimScene

    scene = SimScene.from_dataset(toy_dataset, None, np.eye(4))
    runs = {on: index_scene(scene, tmp_path / f"st{int(on)}.sqlite", np.random.default_rng(3),
                            IndexConfig(mask_noise_mm=0.75, stitch_presses=on)) for on in (False, True)}

    def errors(frags: list) -> np.ndarray:
        return np.array([(p.centre_mm - np.asarray(p.meta["true_centre_mm"])) @ p.normal for f in frags
                         for p in f.patches])

    assert all("stitching" not in f.report for f in runs[False])
    assert sum(f.report["stitching"]["pairs"] for f in runs[True]) > 0
    off, on = errors(runs[False]), errors(runs[True])
    assert len(off) == len(on) and np.std(on) < np.std(off)
    with pytest.raises(ValueError, match="IndexConfig.stitch_presses"):
        IndexConfig(stitch_presses="outline")
