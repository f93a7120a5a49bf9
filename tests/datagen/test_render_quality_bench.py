"""benchmarks/bench_render_quality.py: its PSNR / SSIM on constructed images, and the --quick run end to end."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _load():
    sys.path.insert(0, str(BENCH))
    sys.modules.pop("common", None)  # re-read TRANSFRAG_BENCH_RESULTS
    spec = importlib.util.spec_from_file_location("bench_render_quality", BENCH / "bench_render_quality.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _image(rng: np.random.Generator, h: int = 48, w: int = 64) -> np.ndarray:
    """A smooth gradient with a few edges, so SSIM has structure to compare."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 3.0, y * 4.0, 128 + 60 * np.sin(x / 5.0)], -1)
    img[10:30, 20:40] = rng.uniform(0, 255, 3)
    return np.clip(img, 0, 255).astype(np.uint8)


def _noisy(img: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    return np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)


def test_psnr_identical_is_the_cap_and_noise_lowers_it() -> None:
    mod, rng = _load(), np.random.default_rng(0)
    img = _image(rng)
    assert mod.psnr(img, img) == mod.PSNR_CAP
    light, heavy = mod.psnr(img, _noisy(img, 3, rng)), mod.psnr(img, _noisy(img, 20, rng))
    assert heavy < light < mod.PSNR_CAP
    assert abs(light - 10 * np.log10(255**2 / 9)) < 1.0  # Gaussian noise of sigma 3: ~38.6 dB


def test_psnr_known_value() -> None:
    mod = _load()
    a = np.zeros((8, 8, 3), np.uint8)
    b = a + 1  # MSE 1
    assert mod.psnr(a, b) == pytest.approx(20 * np.log10(255), abs=1e-9)


def test_ssim_identical_is_one_noise_lowers_it_and_it_is_symmetric() -> None:
    mod, rng = _load(), np.random.default_rng(1)
    img = _image(rng)
    assert mod.ssim(img, img) == pytest.approx(1.0, abs=1e-12)
    light, heavy = _noisy(img, 3, rng), _noisy(img, 25, rng)
    s_light, s_heavy = mod.ssim(img, light), mod.ssim(img, heavy)
    assert s_heavy < s_light < 1.0
    assert mod.ssim(light, img) == pytest.approx(s_light, abs=1e-12)
    # a constant shift keeps the structure: far higher SSIM than noise of the same MSE
    shifted = np.clip(img.astype(int) + 25, 0, 255).astype(np.uint8)
    assert mod.ssim(img, shifted) > s_heavy


def test_scores_refuse_mismatched_shapes() -> None:
    mod = _load()
    with pytest.raises(ValueError, match="shapes differ"):
        mod.psnr(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
    with pytest.raises(ValueError, match="shapes differ"):
        mod.ssim(np.zeros((20, 20, 3)), np.zeros((20, 21, 3)))


def test_summarise_means_and_ratios() -> None:
    mod = _load()
    per_scene = {"a": {"authors_256": {"seconds": 10.0, "psnr": 30.0, "ssim": 0.9},
                       "x": {"seconds": 1.0, "psnr": 31.0, "ssim": 0.95}},
                 "b": {"authors_256": {"seconds": 20.0, "psnr": 32.0, "ssim": 0.8},
                       "x": {"seconds": 3.0, "psnr": 31.0, "ssim": 0.85}}}
    m = mod.summarise(per_scene, ["authors_256", "x"])
    assert m["x"]["seconds"] == 2.0 and m["x"]["time_ratio_to_256"] == pytest.approx(2.0 / 15.0)
    assert m["x"]["psnr_minus_256"] == pytest.approx(0.0)
    assert m["authors_256"]["time_ratio_to_256"] == 1.0


@pytest.mark.blender
def test_quick_run_end_to_end_and_resume(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("bpy")
    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path))
    assert _load().main(["--quick", "--scenes", "1"]) == 0
    doc = json.loads((tmp_path / "render_quality_quick.json").read_text())
    fig = doc["figures"]
    assert doc["machine"]["cpu_count"] and fig["quick"] and fig["resolution"] == [64, 48]
    ref = fig["per_scene"]["s0_glass"]["ref_1024"]
    assert ref["psnr"] == 100.0 and ref["ssim"] == pytest.approx(1.0)
    default = fig["mean"]["default_16"]
    assert 10.0 < default["psnr"] < 100.0 and 0.0 < default["ssim"] < 1.0 and default["seconds"] > 0
    assert fig["settings"]["16_no_light_tree"]["cycles_setup"]["cycles_options"] == {"light_tree": False}
    assert (tmp_path / "render_quality_quick.png").is_file()
    parts = sorted((tmp_path / ".render_quality_quick.parts").glob("*.npz"))
    assert len(parts) == 4
    capsys.readouterr()
    # a rerun takes every render from the parts folder and gives the same figures
    assert _load().main(["--quick", "--scenes", "1"]) == 0
    out = capsys.readouterr().out
    assert "(rendered)" not in out and out.count("(cached)") == 4
    again = json.loads((tmp_path / "render_quality_quick.json").read_text())["figures"]
    assert again["per_scene"] == fig["per_scene"] and again["settings"] == fig["settings"]
