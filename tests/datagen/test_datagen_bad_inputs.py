"""Bad inputs to the datagen command lines, one table: each is exit code 2, one ``error:`` line on
stderr naming the field or file, and the disk exactly as it was before (no partial output, no temp
files, nothing written outside the output folder).

Runs the entry points in-process (``datagen.cli.main``, ``datagen.generate.main``,
``datagen.tactile_dataset.main``) on the small fake datasets of tests/writers; nothing renders: the Hydra
apps are replaced by a stub that fails the test if a bad config ever gets that far.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from datagen.writers.atomic import atomic_write_json
from datagen.writers.coco import write_coco
from datagen.writers.manifest import write_manifest
from datagen.writers.sample import write_sample
from tests.writers.conftest import synth_sample, write_meshes

REPO = Path(__file__).resolve().parents[2]


def _dataset(root: Path, indices: tuple[int, ...] = (0, 1), finalize: bool = True) -> Path:
    """A small consistent dataset (64x48 images, 3 fragments each), certified by a manifest."""
    for i in indices:
        meta, rgb, inst, depth = synth_sample(i)
        write_meshes(root, meta)
        write_sample(root, meta, rgb, inst, depth)
    atomic_write_json(root / "dataset.json", {"version": "0.1.0", "global_seed": 7})
    if finalize:
        write_coco(root)
        write_manifest(root)
    return root


def _flip_byte(path: Path, offset: int = -10) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])


def _edit_meta(root: Path, stem: str, edit: Callable[[dict], None]) -> None:
    p = root / "meta" / f"{stem}.json"
    meta = json.loads(p.read_text())
    edit(meta)
    p.write_text(json.dumps(meta))


# --------------------------------------------------------------------------- setups: tmp -> argv


def _merge_traversal(t: Path) -> list[str]:
    # Issue 15, fault 3: this id used to write its mesh to <t>/a/x/pwn.ply, above the output.
    shard = _dataset(t / "a" / "b" / "s0")

    _edit_meta(shard, "000000", lambda m: m["fragments"][0].update(fragment_id="../../../x/pwn"))
    write_manifest(shard)  # the shard certifies its (malicious) meta: only the name check can stop it
    return ["merge", str(t / "a" / "b" / "out"), "--shards", str(shard)]


def _merge_flipped_mesh(t: Path) -> list[str]:
    # Issue 15, fault 4: the merge used to succeed and its new manifest certified the bad bytes.
    shard = _dataset(t / "s0")
    _flip_byte(shard / "meshes" / "000001_o0_f02.ply")
    return ["merge", str(t / "out"), "--shards", str(shard)]


def _merge_truncated_image(t: Path) -> list[str]:
    a, b = _dataset(t / "s0", (0, 1)), _dataset(t / "s1", (2, 3))
    _truncate(b / "images" / "000003.png")
    return ["merge", str(t / "out"), "--shards", str(a), str(b)]


def _merge_no_manifest(t: Path) -> list[str]:
    return ["merge", str(t / "out"), "--shards", str(_dataset(t / "s0", finalize=False))]


def _merge_empty_shard(t: Path) -> list[str]:
    (t / "s0").mkdir()
    return ["merge", str(t / "out"), "--shards", str(t / "s0")]


def _merge_missing_shard(t: Path) -> list[str]:
    return ["merge", str(t / "out"), "--shards", str(t / "absent")]


def _merge_out_under_file(t: Path) -> list[str]:
    (t / "afile").write_text("x")
    return ["merge", str(t / "afile" / "out"), "--shards", str(_dataset(t / "s0"))]


def _merge_over_good_output(t: Path) -> list[str]:
    _dataset(t / "out", (7,))  # an earlier, good merge: must stay exactly as it is
    return ["merge", str(t / "out"), "--shards", str(_dataset(t / "s0"))]


def _merge_twice_listed(t: Path) -> list[str]:
    s = _dataset(t / "s0")
    return ["merge", str(t / "out"), "--shards", str(s), str(t / "s0" / ".." / "s0")]


def _merge_out_inside_shard(t: Path) -> list[str]:
    s = _dataset(t / "s0")
    return ["merge", str(s / "merged"), "--shards", str(s)]


def _merge_mesh_file_outside(t: Path) -> list[str]:
    s = _dataset(t / "s0")
    (t / "secret.ply").write_bytes(b"ply\nsecret")
    _edit_meta(s, "000000", lambda m: m["fragments"][0].update(mesh_file="../secret.ply"))
    write_manifest(s)
    return ["merge", str(t / "out"), "--shards", str(s)]


def _merge_same_image_twice(t: Path) -> list[str]:
    # Two shards of one config holding the same index hold the same image (overlapping shard.index).
    a, b = _dataset(t / "s0", (0, 1)), _dataset(t / "s1", (1, 2))
    for shard in (a, b):
        atomic_write_json(shard / "dataset.json", {"content_hash": "0123456789abcdef"})
        write_manifest(shard)
    return ["merge", str(t / "out"), "--shards", str(a), str(b)]


def _export_truncated_rgb(t: Path) -> list[str]:
    # Issue 15, fault 5: the truncated PNG used to be hard-linked into the export with exit code 0.
    ds = _dataset(t / "ds")
    _truncate(ds / "images" / "000001.png")
    return ["export-authors", str(ds), str(t / "out")]


def _export_truncated_rgb_no_manifest(t: Path) -> list[str]:
    ds = _dataset(t / "ds", finalize=False)
    _truncate(ds / "images" / "000001.png")
    return ["export-authors", str(ds), str(t / "out")]


def _export_flipped_rgb(t: Path) -> list[str]:
    ds = _dataset(t / "ds")
    _flip_byte(ds / "images" / "000000.png", offset=-20)  # may still decode: only the manifest can tell
    return ["export-authors", str(ds), str(t / "out")]


def _export_into_input(t: Path) -> list[str]:
    # Issue 15, fault 5: exporting into the dataset itself used to add rgb/ and anno_mask/ to it.
    ds = _dataset(t / "ds")
    return ["export-authors", str(ds), str(ds)]


def _export_inside_input(t: Path) -> list[str]:
    ds = _dataset(t / "ds")
    return ["export-authors", str(ds), str(ds / "authors")]


def _export_out_under_file(t: Path) -> list[str]:
    (t / "afile").write_text("x")
    return ["export-authors", str(_dataset(t / "ds")), str(t / "afile" / "out")]


def _export_out_foreign(t: Path) -> list[str]:
    (t / "out").mkdir()
    (t / "out" / "notes.txt").write_text("mine")
    return ["export-authors", str(_dataset(t / "ds")), str(t / "out")]


def _export_no_samples(t: Path) -> list[str]:
    (t / "ds").mkdir()
    return ["export-authors", str(t / "ds"), str(t / "out")]


def _export_corrupt_mask(t: Path) -> list[str]:
    ds = _dataset(t / "ds", finalize=False)
    (ds / "masks" / "000001.png").write_bytes(b"not a png")
    return ["export-authors", str(ds), str(t / "out")]


def _preview_out_dir(t: Path) -> list[str]:
    (t / "sheet").mkdir()
    return ["preview", str(_dataset(t / "ds")), "--out", str(t / "sheet")]


def _preview_out_not_png(t: Path) -> list[str]:
    return ["preview", str(_dataset(t / "ds")), "--out", str(t / "sheet.jpg")]


def _preview_out_parent_missing(t: Path) -> list[str]:
    return ["preview", str(_dataset(t / "ds")), "--out", str(t / "no" / "such" / "sheet.png")]


def _preview_max_images_zero(t: Path) -> list[str]:
    return ["preview", str(_dataset(t / "ds")), "--max-images", "0"]


def _preview_certified_dataset(t: Path) -> list[str]:
    # A new preview.png in a certified dataset would make `datagen verify` fail afterwards.
    return ["preview", str(_dataset(t / "ds"))]


def _preview_out_inside_dataset(t: Path) -> list[str]:
    ds = _dataset(t / "ds")
    return ["preview", str(ds), "--out", str(ds / "images" / "sheet.png")]


def _preview_missing_dir(t: Path) -> list[str]:
    return ["preview", str(t / "absent")]


def _verify_missing_dir(t: Path) -> list[str]:
    return ["verify", str(t / "absent")]


def _verify_file(t: Path) -> list[str]:
    (t / "afile").write_text("x")
    return ["verify", str(t / "afile")]


def _finalize_missing_dir(t: Path) -> list[str]:
    return ["finalize", str(t / "absent")]  # used to create it with an empty COCO file


def _finalize_changed_mesh(t: Path) -> list[str]:
    ds = _dataset(t / "ds")
    _flip_byte(ds / "meshes" / "000000_o0_f00.ply")  # bit rot: finalize must not re-certify it
    return ["finalize", str(ds)]


def _finalize_corrupt_depth(t: Path) -> list[str]:
    ds = _dataset(t / "ds", finalize=False)
    (ds / "depth" / "000001.npy").write_bytes(b"junk")
    return ["finalize", str(ds)]


def _finalize_incomplete_sample(t: Path) -> list[str]:
    ds = _dataset(t / "ds", (0, 1), finalize=False)
    (ds / "meta" / "000001.json").unlink()  # a killed run: data files without their meta
    return ["finalize", str(ds)]


def _gen_corrupt_dataset_json(t: Path) -> list[str]:
    (t / "out").mkdir()
    (t / "out" / "dataset.json").write_text("{not json")
    return [*_GEN_SAFE, f"output_dir={t / 'out'}"]


def _gen_other_config_output(t: Path) -> list[str]:
    (t / "out").mkdir()
    (t / "out" / "dataset.json").write_text('{"content_hash": "0123456789abcdef"}')
    return [*_GEN_SAFE, f"output_dir={t / 'out'}"]


def _gen_foreign_output(t: Path) -> list[str]:
    (t / "out").mkdir()
    (t / "out" / "thesis.tex").write_text("mine")
    return [*_GEN_SAFE, f"output_dir={t / 'out'}"]


_GEN_SAFE = ["num_images=1", "resolution=[64,48]", "render.samples=1",
             f"assets_manifest={REPO / 'assets_manifest.yaml'}"]


def _gen(*overrides: str) -> Callable[[Path], list[str]]:
    def setup(t: Path) -> list[str]:
        return [*_GEN_SAFE, f"output_dir={t / 'out'}", *overrides]

    return setup


def _gen_under_file(t: Path) -> list[str]:
    (t / "afile").write_text("x")
    return [*_GEN_SAFE, f"output_dir={t / 'afile' / 'out'}"]


def _gen_hydra_dir_under_file(t: Path) -> list[str]:
    (t / "afile").write_text("x")
    return [*_GEN_SAFE, f"output_dir={t / 'out'}", f"hydra.run.dir={t / 'afile' / 'logs'}"]


def _tdata(*overrides: str, dataset: bool = True, foreign: bool = False) -> Callable[[Path], list[str]]:
    def setup(t: Path) -> list[str]:
        if dataset:
            _dataset(t / "ds", (0,))
        if foreign:
            (t / "ds" / "tactile").mkdir()
            (t / "ds" / "tactile" / "notes.txt").write_text("not frames")
        return [f"dataset_dir={t / 'ds'}", "limit_fragments=1", "max_frames_per_fragment=1", "progress=false",
                *(o.replace("{t}", str(t)) for o in overrides)]

    return setup


def _tdata_corrupt_meta(t: Path) -> list[str]:
    _dataset(t / "ds", (0, 1))
    (t / "ds" / "meta" / "000001.json").write_text("{broken")
    return [f"dataset_dir={t / 'ds'}", "progress=false"]


def _tdata_traversal(t: Path) -> list[str]:
    ds = _dataset(t / "ds", (0,))
    _edit_meta(ds, "000000", lambda m: m["fragments"][0].update(fragment_id="../../x"))
    return [f"dataset_dir={ds}", "progress=false"]


def _cli_usage(*argv: str) -> Callable[[Path], list[str]]:
    return lambda t: list(argv)


@dataclass(frozen=True)
class Case:
    name: str
    entry: str  # "cli" | "gen" | "tdata"
    setup: Callable[[Path], list[str]]
    needle: str  # must appear in the error line: the field or the file


CASES = [
    Case("merge-traversal-fragment-id", "cli", _merge_traversal, "fragment_id"),
    Case("merge-flipped-mesh-byte", "cli", _merge_flipped_mesh, "checksum mismatch for meshes/000001_o0_f02.ply"),
    Case("merge-truncated-image", "cli", _merge_truncated_image, "images/000003.png"),
    Case("merge-shard-without-manifest", "cli", _merge_no_manifest, "manifest.json"),
    Case("merge-empty-shard", "cli", _merge_empty_shard, "no complete samples"),
    Case("merge-missing-shard", "cli", _merge_missing_shard, "absent"),
    Case("merge-out-under-file", "cli", _merge_out_under_file, "afile is not a directory"),
    Case("merge-over-good-output", "cli", _merge_over_good_output, "already holds"),
    Case("merge-shard-listed-twice", "cli", _merge_twice_listed, "listed twice"),
    Case("merge-out-inside-shard", "cli", _merge_out_inside_shard, "must not be a shard"),
    Case("merge-mesh-file-outside-shard", "cli", _merge_mesh_file_outside, "mesh_file"),
    Case("merge-same-image-twice", "cli", _merge_same_image_twice, "both hold image 000001"),
    Case("export-truncated-rgb", "cli", _export_truncated_rgb, "images/000001.png"),
    Case("export-truncated-rgb-no-manifest", "cli", _export_truncated_rgb_no_manifest, "images/000001.png"),
    Case("export-flipped-rgb-byte", "cli", _export_flipped_rgb, "images/000000.png"),
    Case("export-into-input", "cli", _export_into_input, "inside the dataset"),
    Case("export-inside-input", "cli", _export_inside_input, "inside the dataset"),
    Case("export-out-under-file", "cli", _export_out_under_file, "afile is not a directory"),
    Case("export-out-holds-other-files", "cli", _export_out_foreign, "notes.txt"),
    Case("export-no-samples", "cli", _export_no_samples, "no complete samples"),
    Case("export-corrupt-mask", "cli", _export_corrupt_mask, "masks/000001.png"),
    Case("preview-out-is-dir", "cli", _preview_out_dir, "is a directory"),
    Case("preview-out-not-png", "cli", _preview_out_not_png, "sheet.jpg"),
    Case("preview-out-parent-missing", "cli", _preview_out_parent_missing, "does not exist"),
    Case("preview-max-images-zero", "cli", _preview_max_images_zero, "--max-images"),
    Case("preview-certified-dataset", "cli", _preview_certified_dataset, "manifest.json"),
    Case("preview-out-inside-dataset", "cli", _preview_out_inside_dataset, "inside the dataset"),
    Case("preview-missing-dir", "cli", _preview_missing_dir, "absent"),
    Case("verify-missing-dir", "cli", _verify_missing_dir, "absent"),
    Case("verify-file", "cli", _verify_file, "afile"),
    Case("finalize-missing-dir", "cli", _finalize_missing_dir, "absent"),
    Case("finalize-changed-mesh", "cli", _finalize_changed_mesh, "meshes/000000_o0_f00.ply"),
    Case("finalize-corrupt-depth", "cli", _finalize_corrupt_depth, "depth/000001.npy"),
    Case("finalize-incomplete-sample", "cli", _finalize_incomplete_sample, "images/000001.png"),
    Case("gen-unknown-object-kind", "gen", _gen("objects.kinds.teapot=1.0"), "objects.kinds.teapot"),
    Case("gen-unknown-material", "gen", _gen("materials.weights.wood=1.0"), "materials.weights.wood"),
    Case("gen-unknown-material-section", "gen", _gen("materials.wood.ior=[1.4,1.5]"), "materials.wood"),
    Case("gen-nan-light-power", "gen", _gen("lights.power=[nan,5]"), "lights.power"),
    Case("gen-inf-camera-distance", "gen", _gen("camera.distance=[0.2,inf]"), "camera.distance"),
    Case("gen-nan-margin", "gen", _gen("fracture.margin=nan"), "fracture.margin"),
    Case("gen-nan-placement-area", "gen", _gen("placement.area=[nan,0.1]"), "placement.area"),
    Case("gen-huge-resolution", "gen", _gen("resolution=[100000,100000]"), "resolution"),
    Case("gen-unknown-device", "gen", _gen("render.device=TPU"), "render.device"),
    Case("gen-output-under-file", "gen", _gen_under_file, "output_dir"),
    Case("gen-hydra-run-dir-under-file", "gen", _gen_hydra_dir_under_file, "hydra.run.dir"),
    Case("tdata-hydra-run-dir-under-file", "tdata", _tdata("hydra.run.dir={t}/ds/dataset.json/logs"), "hydra.run.dir"),
    Case("gen-unknown-preset", "gen", _gen("preset=nope"), "preset"),
    Case("gen-unparsable-override", "gen", _gen("lights.power=[1,"), "lights.power"),
    Case("gen-bad-sweep-combination", "gen", _gen("-m", "num_images=4", "shard.count=2", "shard.index=0,1,2"),
         "shard.index"),
    Case("gen-more-shards-than-images", "gen", _gen("shard.count=2"), "shard.count"),
    Case("gen-missing-assets-manifest", "gen", _gen("assets_manifest=/nonexistent/assets.yaml"), "assets.yaml"),
    Case("gen-corrupt-dataset-json-in-output", "gen", _gen_corrupt_dataset_json, "dataset.json"),
    Case("gen-output-holds-other-config", "gen", _gen_other_config_output, "different config"),
    Case("tdata-corrupt-source-meta", "tdata", _tdata_corrupt_meta, "meta/000001.json"),
    Case("tdata-traversal-fragment-id", "tdata", _tdata_traversal, "fragment_id"),
    Case("cli-no-command", "cli", _cli_usage(), "datagen"),
    Case("cli-merge-without-out", "cli", _cli_usage("merge"), "out"),
    Case("cli-preview-max-images-not-int", "cli", _cli_usage("preview", "ds", "--max-images", "many"), "many"),
    Case("gen-output-holds-foreign-files", "gen", _gen_foreign_output, "thesis.tex"),
    Case("tdata-output-holds-foreign-files", "tdata", _tdata(foreign=True), "notes.txt"),
    Case("tdata-huge-sensor", "tdata", _tdata("sensor.width_px=100000"), "sensor.width_px"),
    Case("tdata-dataset-dir-is-file", "tdata", _tdata("dataset_dir={t}/ds/dataset.json"), "not a directory"),
    Case("tdata-missing-dataset-dir", "tdata", _tdata(dataset=False), "dataset_dir"),
    Case("tdata-unknown-key", "tdata", _tdata("sensorr.width_px=3"), "sensorr"),
    Case("tdata-output-inside-dataset", "tdata", _tdata("output_dir={t}/ds/images"), "output_dir"),
    Case("tdata-output-under-file", "tdata", _tdata("output_dir={t}/ds/dataset.json/x"), "output_dir"),
    Case("tdata-nan-depth", "tdata", _tdata("depth_range_mm=[nan,1.0]"), "depth_range_mm"),
]


def _tree(root: Path) -> dict[str, str]:
    """Every path under ``root`` with its content hash (dirs and links marked), to compare before/after."""
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = p.relative_to(root).as_posix()
            if p.is_symlink():
                out[rel] = "link:" + os.readlink(p)
            elif p.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _no_hydra_app(*_args: object, **_kwargs: object) -> Callable:
    def decorator(_fn: Callable) -> Callable:
        def app(*_a: object, **_k: object) -> None:
            raise AssertionError("a bad config reached the Hydra app")

        return app

    return decorator


def _run(entry: str, argv: list[str], monkeypatch: pytest.MonkeyPatch) -> int:
    if entry == "cli":
        from datagen.cli import main

        try:
            return main(argv)
        except SystemExit as exc:  # argparse usage errors exit from inside the parser
            return int(exc.code)
    if entry == "gen":
        import datagen.generate as generate

        monkeypatch.setattr(generate, "_app", _no_hydra_app()(None), raising=False)
        main = generate.main
    else:
        import hydra

        import datagen.tactile_dataset as tactile

        monkeypatch.setattr(hydra, "main", _no_hydra_app)
        main = tactile.main
    monkeypatch.setattr("sys.argv", ["prog", *argv])
    with pytest.raises(SystemExit) as info:
        main(argv)
    return int(info.value.code)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input(case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                   capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "w"
    work.mkdir()
    argv = case.setup(work)
    monkeypatch.chdir(work)  # Hydra apps would make run folders under the cwd: they must not appear either
    before = _tree(work)
    capsys.readouterr()
    rc = _run(case.entry, argv, monkeypatch)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, f"exit code {rc}, stderr: {err!r}"
    assert len(lines) == 1 and lines[0].startswith("error: "), f"expected one error line, got {err!r}"
    assert case.needle in lines[0], f"{case.needle!r} not in {lines[0]!r}"
    assert _tree(work) == before, "the command left files behind or changed the inputs"


def test_readonly_output_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:
    # The suite may run as root, which ignores permission bits: make the check itself see a read-only dir.
    import datagen.generate as generate

    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr("datagen.config.os.access",
                        lambda p, mode: False if Path(p) == locked else real_access(p, mode))
    monkeypatch.setattr(generate, "_app", _no_hydra_app()(None))
    with pytest.raises(SystemExit) as info:
        generate.main([*_GEN_SAFE, f"output_dir={locked / 'out'}"])
    err = capsys.readouterr().err.strip()
    assert info.value.code == 2 and err == f"error: output_dir: directory {locked} is not writable"
    assert list(locked.iterdir()) == []


def test_cases_cover_every_command() -> None:
    assert len(CASES) >= 20
    commands = {c.name.split("-")[0] for c in CASES if c.entry == "cli"}
    assert {"merge", "export", "preview", "verify", "finalize"} <= commands
    assert {c.entry for c in CASES} == {"cli", "gen", "tdata"}
