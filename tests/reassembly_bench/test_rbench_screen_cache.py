"""benchmarks/screen_exp5_match.py: the built-object cache is keyed by exactly what building runs."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROJECT = ("core", "datagen", "simworld", "reassembly")


def _modules_building_loads() -> list[str]:
    """Project source files loaded by what ``build_object`` calls, in a fresh interpreter."""
    code = ("import json, sys\n"
            "import simworld.face_presses, simworld.scenes\n"
            "print(json.dumps([getattr(m, '__file__', None) or '' for m in list(sys.modules.values())]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    files = [Path(f).resolve() for f in json.loads(out.stdout.strip().splitlines()[-1]) if f]
    rel = [str(f.relative_to(ROOT)) for f in files if f.is_relative_to(ROOT)]
    return sorted(r for r in rel if r.split("/")[0] in PROJECT)


def _covered(rel: str, sources: tuple[str, ...]) -> bool:
    return any(rel == s or rel.startswith(s.rstrip("/") + "/") for s in sources)


def test_build_sources_cover_every_module_building_loads(bench_module) -> None:
    screen = bench_module("screen_exp5_match")
    loaded = _modules_building_loads()
    assert "reassembly/face_match.py" in loaded and "simworld/scenes.py" in loaded
    missing = [m for m in loaded if not _covered(m, screen.BUILD_SOURCES)]
    assert not missing, f"building loads {missing}, which the cache key leaves out"
    # Negative control: without the fusion's module the check would catch the gap.
    short = tuple(s for s in screen.BUILD_SOURCES if s != "reassembly/contour.py")
    assert [m for m in loaded if not _covered(m, short)] == ["reassembly/contour.py"]


def test_the_key_leaves_the_matcher_out_and_follows_the_builder(bench_module) -> None:
    screen = bench_module("screen_exp5_match")
    assert not any(s.startswith("reassembly/matching") or s in ("reassembly", "reassembly/assembly.py")
                   for s in screen.BUILD_SOURCES)
    key = screen.build_fingerprint()
    assert len(key) == 64 and key == screen.build_fingerprint()


def test_shards_parse_and_bad_ones_name_the_option(bench_module) -> None:
    import pytest

    screen = bench_module("screen_exp5_match")
    assert screen.parse_shard("0/1") == (0, 1) and screen.parse_shard("2/3") == (2, 3)
    for bad in ("3/3", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(SystemExit, match="--shard"):
            screen.parse_shard(bad)
