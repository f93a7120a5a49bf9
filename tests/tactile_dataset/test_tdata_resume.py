"""A killed run (simulated by raising after N frames) resumes without re-rendering finished frames."""

from __future__ import annotations

from pathlib import Path

import pytest

from datagen.tactile_dataset import run
from datagen.tactile_io import frame_paths, list_tactile_frames
from datagen.writers.manifest import check_manifest
from tests.tactile_dataset.conftest import make_cfg


class Killed(RuntimeError):
    pass


def _tree_bytes(root: Path) -> dict[str, bytes]:
    skip = {"dataset.json", "manifest.json", "preview.png"}
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in skip and "/meta/" not in f"/{p.relative_to(root).as_posix()}"}


def test_kill_and_resume(visual_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    cfg = make_cfg(visual_dataset, out)
    done: list[str] = []

    def die_after_four(frame_id: str) -> None:
        done.append(frame_id)
        if len(done) == 4:
            raise Killed(frame_id)

    with pytest.raises(Killed):
        run(cfg, after_frame=die_after_four)
    assert list_tactile_frames(out) == sorted(done)
    assert not (out / "manifest.json").exists()
    stamps = {f: frame_paths(out, f).rgb.stat().st_mtime_ns for f in done}
    # A half-written frame: data files present but no meta; it must be redone.
    half = frame_paths(out, "000000_o0_f01_c000")
    half.rgb.parent.mkdir(parents=True, exist_ok=True)
    half.rgb.write_bytes(b"truncated")

    again: list[str] = []
    summary = run(cfg, after_frame=again.append)
    assert not set(again) & set(done), "finished frames were re-rendered"
    assert summary["skipped"] == 4 and summary["rendered"] == len(again) == 11
    assert {f: frame_paths(out, f).rgb.stat().st_mtime_ns for f in done} == stamps
    assert check_manifest(out) == []

    # Nothing left: a third run renders nothing.
    assert run(cfg, after_frame=again.append)["rendered"] == 0

    # The resumed dataset equals a clean run, byte for byte.
    clean = tmp_path / "clean"
    run(make_cfg(visual_dataset, clean))
    assert _tree_bytes(out) == _tree_bytes(clean)
