"""benchmarks/bench_material_signal.py: the diagnosis finds a signal that is there and none that is not."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import bench_material_signal as sig  # noqa: E402


def _fragments(rng: np.random.Generator, separation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """40 fragments of 4 classes x 3 frames; class means ``separation`` apart in 3 of 6 features."""
    x, y, g = [], [], []
    for f in range(40):
        c = f % 4
        for _ in range(3):
            v = rng.normal(size=6)
            v[:3] += separation * np.eye(4)[c][:3] if c < 3 else 0.0
            x.append(v)
            y.append(c)
            g.append(f"f{f}")
    return np.array(x), np.array(y), np.array(g)


def test_separable_classes_are_found_and_noise_is_not() -> None:
    rng = np.random.default_rng(0)
    x, y, g = _fragments(rng, separation=6.0)
    good = sig.cross_validate(x, y, g, 4, 5, np.random.default_rng(1))
    assert good["fragment_accuracy"] >= 0.95 and good["fragments"] == 40 and good["frames"] == 120
    assert np.trace(np.array(good["confusion_fragments"])) == round(good["fragment_accuracy"] * 40)
    x, y, g = _fragments(rng, separation=0.0)  # negative control: same features, no class signal
    none = sig.cross_validate(x, y, g, 4, 5, np.random.default_rng(1))
    assert none["fragment_accuracy"] < 0.5 and none["chance_fragment"] == 0.25


def test_frame_features_need_a_contact() -> None:
    frame = np.full((60, 80, 3), 120, np.uint8)
    contact = np.zeros((60, 80), bool)
    assert sig.frame_features(frame, frame, contact) is None
    contact[20:40, 20:60] = True
    pressed = frame.copy()
    pressed[contact] = 160
    v = sig.frame_features(pressed, frame, contact)
    assert v is not None and v.shape == (len(sig.FEATURES),) and np.isfinite(v).all()


def test_crop_features_see_a_tint() -> None:
    """A red-tinted fragment on grey reads as more saturated and redder (CIELAB a*) than a clear one."""
    grey = np.full((60, 80, 3), 128, np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[15:45, 20:60] = True
    assert sig.crop_features(grey, np.zeros_like(mask)) is None
    clear, tinted = grey.copy(), grey.copy()
    clear[mask] = 140
    tinted[mask] = (170, 110, 110)  # RGB
    fc, ft = sig.crop_features(clear, mask), sig.crop_features(tinted, mask)
    assert fc.shape == ft.shape == (len(sig.VISUAL_FEATURES),)
    i_a, i_sat = sig.VISUAL_FEATURES.index("a_in_minus_around"), sig.VISUAL_FEATURES.index("saturation_in_minus_around")
    assert ft[i_a] > fc[i_a] + 10 and ft[i_sat] > fc[i_sat] + 30
