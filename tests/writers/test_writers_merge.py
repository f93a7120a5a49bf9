from __future__ import annotations

import json
from pathlib import Path

import pytest

from datagen.writers.coco import write_coco
from datagen.writers.layout import DatasetFileError
from datagen.writers.manifest import write_manifest
from datagen.writers.merge import MergeCollisionWarning, merge_shards
from datagen.writers.sample import list_complete_stems, read_meta
from datagen.writers.verify import verify_dataset


def test_merge_with_collision(tmp_path: Path, make_dataset) -> None:
    a = make_dataset(tmp_path / "shard_a", [0, 1, 2])
    b = make_dataset(tmp_path / "shard_b", [2, 3])
    out = tmp_path / "merged"
    with pytest.warns(MergeCollisionWarning, match="000002->000004"):
        assert merge_shards([a, b], out) == out
    assert list_complete_stems(out) == ["000000", "000001", "000002", "000003", "000004"]
    assert verify_dataset(out) == []
    rekeyed = read_meta(out, "000004")
    assert (rekeyed["image_id"], rekeyed["index"], rekeyed["stem"]) == (4, 4, "000004")
    assert rekeyed["merged_from"] == {"shard": "shard_b", "shard_index": 1, "stem": "000002"}
    assert [f["fragment_id"] for f in rekeyed["fragments"]] == [f"000004_o0_f0{k}" for k in range(3)]
    assert all(f["object_id"] == "000004_o0" for f in rekeyed["fragments"])
    assert (out / "meshes" / "000004_o0_f01.ply").is_file()
    kept = read_meta(out, "000002")
    assert kept["merged_from"]["shard"] == "shard_a"
    assert kept["fragments"][0]["fragment_id"] == "000002_o0_f00"
    coco = json.loads((out / "annotations" / "coco_instances.json").read_text())
    assert sorted(im["id"] for im in coco["images"]) == [0, 1, 2, 3, 4]
    fids = [an["attributes"]["fragment_id"] for an in coco["annotations"]]
    assert len(fids) == len(set(fids))
    ds = json.loads((out / "dataset.json").read_text())
    assert [s["name"] for s in ds["merged_from"]] == ["shard_a", "shard_b"]
    # the shard itself is untouched
    assert list_complete_stems(b) == ["000002", "000003"] and verify_dataset(out, checksums=True) == []
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_merge_disjoint_no_warning(tmp_path: Path, make_dataset, recwarn) -> None:
    a = make_dataset(tmp_path / "a", [0, 1])
    b = make_dataset(tmp_path / "b", [10, 11])
    merge_shards([a, b], tmp_path / "m")
    assert not [w for w in recwarn if issubclass(w.category, MergeCollisionWarning)]
    assert list_complete_stems(tmp_path / "m") == ["000000", "000001", "000010", "000011"]
    assert verify_dataset(tmp_path / "m") == []


def test_merge_bad_inputs(tmp_path: Path, make_dataset) -> None:
    a = make_dataset(tmp_path / "a", [0])
    with pytest.raises(ValueError, match="no shard"):
        merge_shards([], tmp_path / "m")
    with pytest.raises(ValueError, match="listed twice"):
        merge_shards([a, a], tmp_path / "m")
    with pytest.raises(ValueError, match="must not be a shard"):
        merge_shards([a], a / "sub")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(ValueError, match=r"already holds \[.x.\]"):
        merge_shards([a], tmp_path / "full")


def test_merge_renames_colliding_fragment_ids_and_links(tmp_path: Path, make_dataset) -> None:
    a = make_dataset(tmp_path / "a", [0])
    b = make_dataset(tmp_path / "b", [1])
    # Shard b names its fragments like shard a (no stem prefix): ids would clash after the merge.
    meta_b = json.loads((b / "meta" / "000001.json").read_text())
    for frag in meta_b["fragments"]:
        new = frag["fragment_id"].replace("000001", "000000")
        (b / frag["mesh_file"]).rename(b / f"meshes/{new}.ply")
        frag["fragment_id"], frag["mesh_file"] = new, f"meshes/{new}.ply"
    (b / "meta" / "000001.json").write_text(json.dumps(meta_b))
    write_coco(b)
    write_manifest(b)  # the shard was made that way: it is consistent and certified
    with pytest.warns(MergeCollisionWarning, match="fragment ids collided"):
        merge_shards([a, b], tmp_path / "m")
    fids = [f["fragment_id"] for f in read_meta(tmp_path / "m", "000001")["fragments"]]
    assert fids == ["000000_o0_f00_m1", "000000_o0_f01_m1", "000000_o0_f02_m1"]
    assert verify_dataset(tmp_path / "m") == []
    # same filesystem: data files are hard links, not copies
    assert (tmp_path / "m" / "images" / "000000.png").stat().st_nlink == 2


def test_merge_missing_mesh_is_an_error(tmp_path: Path, make_dataset) -> None:
    a = make_dataset(tmp_path / "a", [0])
    (a / "meshes" / "000000_o0_f01.ply").unlink()
    with pytest.raises(DatasetFileError, match=r"fails verification .*mesh file missing: meshes/000000_o0_f01.ply"):
        merge_shards([a], tmp_path / "m")
    assert not (tmp_path / "m").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]  # staging dir removed


def test_merge_into_parent_of_shards(tmp_path: Path, make_dataset) -> None:
    # The pipeline renders shards to <out>/shards/shard_NNN and merges into <out> itself.
    out = tmp_path / "out"
    a = make_dataset(out / "shards" / "shard_000", [0, 1])
    b = make_dataset(out / "shards" / "shard_001", [2, 3])
    assert merge_shards([a, b], out) == out
    assert list_complete_stems(out) == ["000000", "000001", "000002", "000003"]
    assert verify_dataset(out) == []
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    assert not any(p.startswith("shards/") for p in manifest)  # shards are datasets of their own
    assert verify_dataset(a) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    # a second merge would clobber the first
    with pytest.raises(ValueError, match="already holds"):
        merge_shards([a, b], out)


def test_merge_keeps_the_generators_own_run_logs_in_the_root(tmp_path: Path, make_dataset) -> None:
    # Sharded `python -m datagen.generate ... shard.index=I` runs write Hydra's run folder to <out>/logs/hydra
    # (conf/dataset.yaml) before the merge into <out>: that folder is not in the way, and stays.
    out = tmp_path / "out"
    a = make_dataset(out / "shards" / "shard_000", [0, 1])
    b = make_dataset(out / "shards" / "shard_001", [2, 3])
    (out / "logs" / "hydra").mkdir(parents=True)
    (out / "logs" / "hydra" / "generate.log").write_text("run log\n")
    assert merge_shards([a, b], out) == out
    assert list_complete_stems(out) == ["000000", "000001", "000002", "000003"]
    assert (out / "logs" / "hydra" / "generate.log").read_text() == "run log\n" and verify_dataset(out) == []
    # A file named logs is not the run folder: still refused.
    other = tmp_path / "other"
    c = make_dataset(other / "shards" / "shard_000", [0])
    (other / "logs").write_text("x")
    with pytest.raises(ValueError, match=r"already holds \['logs'\]"):
        merge_shards([c], other)


def _edit_meta(root: Path, stem: str, **changes: str) -> None:
    p = root / "meta" / f"{stem}.json"
    meta = json.loads(p.read_text())
    meta["fragments"][0].update(changes)
    p.write_text(json.dumps(meta))


@pytest.mark.parametrize("changes", [
    {"fragment_id": "../../../x/pwn"},
    {"fragment_id": ".hidden"},
    {"mesh_file": "../../secret.ply"},
])
def test_merge_checks_every_name_before_writing(tmp_path: Path, make_dataset, monkeypatch, changes) -> None:
    # Even when shard verification is bypassed, the plan refuses names that leave the output.
    import datagen.writers.merge as merge

    shard = make_dataset(tmp_path / "a" / "b" / "s0", [0, 1])
    _edit_meta(shard, "000001", **changes)
    (tmp_path / "a" / "secret.ply").write_bytes(b"ply\n")
    monkeypatch.setattr(merge, "_verify_shards", lambda shards: {})
    before = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
    with pytest.raises(DatasetFileError, match=r"fragment_id|mesh_file"):
        merge_shards([shard], tmp_path / "a" / "b" / "out")
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == before


def test_merge_refuses_bytes_changed_after_verification(tmp_path: Path, make_dataset, monkeypatch) -> None:
    # A file that changes between the shard check and the link must not get certified by the merge.
    import datagen.writers.merge as merge

    shard = make_dataset(tmp_path / "s0", [0])
    real_verify = merge._verify_shards

    def verify_then_rot(shards):
        certified = real_verify(shards)
        p = shard / "meshes" / "000000_o0_f01.ply"
        data = bytearray(p.read_bytes())
        data[-1] ^= 0xFF
        p.write_bytes(bytes(data))
        return certified

    monkeypatch.setattr(merge, "_verify_shards", verify_then_rot)
    with pytest.raises(DatasetFileError, match=r"000000_o0_f01.ply changed during the merge"):
        merge_shards([shard], tmp_path / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s0"]


def test_merge_into_shard_parent_rolls_back_a_failed_move(tmp_path: Path, make_dataset, monkeypatch) -> None:
    import datagen.writers.merge as merge

    out = tmp_path / "out"
    a = make_dataset(out / "shards" / "shard_000", [0])
    real_rename, calls = merge.os.rename, []

    def failing_rename(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(28, "No space left on device", str(dst))
        return real_rename(src, dst)

    monkeypatch.setattr(merge.os, "rename", failing_rename)
    with pytest.raises(OSError, match="No space left"):
        merge_shards([a], out)
    assert sorted(p.name for p in out.iterdir()) == ["shards"]  # nothing half merged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert verify_dataset(a) == []


def test_merge_rekeys_runs_of_different_configs_but_refuses_one_image_twice(tmp_path: Path, make_dataset) -> None:
    from datagen.writers.atomic import atomic_write_json

    a, b = make_dataset(tmp_path / "seed0", [0, 1]), make_dataset(tmp_path / "seed1", [0, 1])
    for shard, digest in ((a, "aaaa"), (b, "bbbb")):  # e.g. two runs with different seeds
        atomic_write_json(shard / "dataset.json", {"content_hash": digest})
        write_manifest(shard)
    with pytest.warns(MergeCollisionWarning, match="re-keyed"):
        merge_shards([a, b], tmp_path / "m")
    assert list_complete_stems(tmp_path / "m") == ["000000", "000001", "000002", "000003"]
    atomic_write_json(b / "dataset.json", {"content_hash": "aaaa"})  # now: the same images twice
    write_manifest(b)
    with pytest.raises(DatasetFileError, match="both hold image 000000 of the same config"):
        merge_shards([a, b], tmp_path / "m2")
    assert not (tmp_path / "m2").exists()
