from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from datagen.writers import atomic
from datagen.writers.atomic import to_json_text
from datagen.writers.layout import DatasetFileError
from datagen.writers.sample import is_sample_complete, list_complete_stems, read_sample, write_sample


def test_roundtrip(tmp_path: Path, synth) -> None:
    meta, rgb, inst, depth = synth(17, hidden=1)
    written = write_sample(tmp_path, meta, rgb, inst, depth)
    assert "pixel_count" not in meta["fragments"][0]  # caller's dict untouched
    s = read_sample(tmp_path, "000017")
    assert np.array_equal(s.rgb, rgb)
    assert np.array_equal(s.instances, inst) and s.instances.dtype == np.uint16
    assert np.array_equal(s.mask, np.where(inst > 0, 255, 0))
    assert s.depth.dtype == np.float32 and np.array_equal(s.depth, depth)
    assert s.meta == json.loads(to_json_text(written))
    f0, f_hidden = s.meta["fragments"][0], s.meta["fragments"][-1]
    ys, xs = np.nonzero(inst == 1)
    assert f0["pixel_count"] == len(xs)
    assert f0["bbox"] == [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
    assert f_hidden["pixel_count"] == 0 and f_hidden["bbox"] == [0, 0, 0, 0]
    assert is_sample_complete(tmp_path, "000017")
    assert list_complete_stems(tmp_path) == ["000017"]


def test_meta_written_last(tmp_path: Path, synth, monkeypatch: pytest.MonkeyPatch) -> None:
    meta, rgb, inst, depth = synth(3)
    order: list[str] = []
    real_bytes = atomic.atomic_write_bytes

    def spy(path, data):
        order.append(Path(path).parent.name)
        return real_bytes(path, data)

    monkeypatch.setattr(atomic, "atomic_write_bytes", spy)
    write_sample(tmp_path, meta, rgb, inst, depth)
    assert order == ["images", "masks", "instances", "depth", "meta"]


def test_crash_before_meta_leaves_incomplete_sample(tmp_path: Path, synth, monkeypatch) -> None:
    meta, rgb, inst, depth = synth(4)

    def killed(path, array):
        raise KeyboardInterrupt

    monkeypatch.setattr("datagen.writers.sample.atomic_save_npy", killed)
    with pytest.raises(KeyboardInterrupt):
        write_sample(tmp_path, meta, rgb, inst, depth)
    assert not is_sample_complete(tmp_path, "000004")
    assert list_complete_stems(tmp_path) == []


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("instances", np.zeros((24, 64), np.uint16), r"instances has shape \(24, 64\), expected \(48, 64\)"),
        ("instances", np.zeros((48, 64), np.float32), "instances has dtype float32"),
        ("rgb", np.zeros((48, 64, 4), np.uint8), r"rgb has shape \(48, 64, 4\)"),
        ("rgb", np.zeros((48, 64, 3), np.float32), "rgb has dtype float32, expected uint8"),
        ("depth", np.full((48, 64), np.inf, np.float32), "depth has 3072 non-finite values"),
        ("depth", np.zeros((48, 64), np.int32), "depth has dtype int32"),
    ],
)
def test_bad_arrays(tmp_path: Path, synth, field: str, value: np.ndarray, message: str) -> None:
    meta, rgb, inst, depth = synth(5)
    arrays = {"rgb": rgb, "instances": inst, "depth": depth, field: value}
    with pytest.raises(ValueError, match=message):
        write_sample(tmp_path, meta, **arrays)
    assert not (tmp_path / "meta").exists()


def test_undeclared_instance_id(tmp_path: Path, synth) -> None:
    meta, rgb, inst, depth = synth(6)
    inst[0, 0] = 9
    with pytest.raises(ValueError, match=r"ids \[9\] not declared"):
        write_sample(tmp_path, meta, rgb, inst, depth)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda m: m.pop("camera"), "missing required key 'camera'"),
        (lambda m: m.update(image_id=99), "must equal int"),
        (lambda m: m["fragments"][0].update(material="diamond"), r"fragments\[0\].material must be one of"),
        (lambda m: m["fragments"][1].update(instance_id=1), "instance_id 1 is used by two fragments"),
        (lambda m: m["camera"].update(cam_to_world=np.eye(4)), "not inverses"),
        (lambda m: m["fragments"][0].update(pose_world=np.eye(3)), r"pose_world has shape \(3, 3\)"),
    ],
)
def test_bad_meta(tmp_path: Path, synth, mutate, message: str) -> None:
    meta, rgb, inst, depth = synth(8)
    mutate(meta)
    with pytest.raises(ValueError, match=message):
        write_sample(tmp_path, meta, rgb, inst, depth)


def test_read_errors_name_the_file(tmp_path: Path, synth) -> None:
    meta, rgb, inst, depth = synth(9)
    write_sample(tmp_path, meta, rgb, inst, depth)
    (tmp_path / "depth" / "000009.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(DatasetFileError, match=r"depth/000009.npy"):
        read_sample(tmp_path, "000009")
    (tmp_path / "instances" / "000009.png").write_bytes(b"not a png")
    with pytest.raises(DatasetFileError, match=r"cannot decode image.*instances/000009.png"):
        read_sample(tmp_path, "000009")
    (tmp_path / "masks" / "000009.png").unlink()
    with pytest.raises(DatasetFileError, match=r"missing file: .*masks/000009.png"):
        read_sample(tmp_path, "000009")
    assert not is_sample_complete(tmp_path, "000009")
    with pytest.raises(DatasetFileError, match="missing file"):
        read_sample(tmp_path, "000010")
