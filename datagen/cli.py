"""``datagen`` command: verify, preview, export to the authors' layout, merge shards, finalise.

Rendering itself is the Hydra app ``python -m datagen.generate`` (``make dataset``), so that
every parameter can be overridden and swept; these are the small tools around it.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from core.cli import ArgumentParser, report


def _verify(args: argparse.Namespace) -> int:
    from datagen.writers.layout import DatasetFileError
    from datagen.writers.verify import verify_dataset

    if not args.dir.is_dir():
        raise DatasetFileError(f"verify: dataset directory does not exist: {args.dir}" if not args.dir.exists()
                               else f"verify: not a directory: {args.dir}")
    problems = verify_dataset(args.dir)
    for p in problems:
        print(p)
    print(f"{args.dir}: {'OK' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


def _preview(args: argparse.Namespace) -> int:
    from datagen.writers.atomic import atomic_save_png, encode_png
    from datagen.writers.finalize import check_dataset_dir
    from datagen.writers.layout import MANIFEST_JSON, PREVIEW_PNG
    from datagen.writers.preview import check_preview_out, render_preview

    if args.max_images < 1:
        raise ValueError(f"preview --max-images: must be >= 1, got {args.max_images}")
    root = check_dataset_dir(args.dir)
    default = root / PREVIEW_PNG
    out = check_preview_out(args.out) if args.out is not None else default
    inside = root.resolve() in out.resolve().parents
    if inside and out.resolve() != default.resolve():
        raise ValueError(f"preview --out: {out} is inside the dataset {root}; write the sheet elsewhere")
    sheet = render_preview(root, max_images=args.max_images)
    if out.resolve() == default.resolve() and (root / MANIFEST_JSON).is_file():
        # The dataset's manifest certifies preview.png: rewriting it with other bytes breaks verify.
        data = encode_png(sheet, what=str(out))
        if not out.is_file() or out.read_bytes() != data:
            raise ValueError(f"preview: {out} is covered by {root / MANIFEST_JSON}; use --out FILE.png, or "
                             f"`datagen finalize {root}` to rebuild the dataset's own preview")
        print(out)
        return 0
    print(atomic_save_png(out, sheet))
    return 0


def _export(args: argparse.Namespace) -> int:
    from datagen.writers.authors_layout import export_authors_layout

    print(export_authors_layout(args.dir, args.out))
    return 0


def _merge(args: argparse.Namespace) -> int:
    from datagen.writers.merge import merge_shards

    shards = args.shards or sorted((args.out / "shards").glob("shard_*"))
    if not shards:
        return report(f"no shards given and none under {args.out / 'shards'}")
    # merge_shards verifies the shards and writes COCO, preview and manifest inside its staging dir.
    print(merge_shards([Path(s) for s in shards], args.out))
    return 0


def _finalize(args: argparse.Namespace) -> int:
    from datagen.writers.finalize import finalize_dataset

    finalize_dataset(args.dir)
    print(args.dir)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="datagen", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    p = sub.add_parser("verify", help="check files, checksums, masks and COCO of a dataset")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_verify)
    p = sub.add_parser("preview", help="write a contact sheet PNG with mask overlays")
    p.add_argument("dir", type=Path)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--max-images", type=int, default=24)
    p.set_defaults(func=_preview)
    p = sub.add_parser("export-authors", help="write the authors' rgb/*.png + anno_mask/*.npy layout")
    p.add_argument("dir", type=Path)
    p.add_argument("out", type=Path)
    p.set_defaults(func=_export)
    p = sub.add_parser("merge", help="merge shard datasets into one (unique ids), then finalise it")
    p.add_argument("out", type=Path)
    p.add_argument("--shards", type=Path, nargs="*")
    p.set_defaults(func=_merge)
    p = sub.add_parser("finalize", help="(re)write COCO, preview and manifest of a dataset dir")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_finalize)
    args = parser.parse_args(argv)
    # Warnings (e.g. re-keyed stems in a merge) as one "warning: ..." line each, not file:line + source.
    warnings.showwarning = lambda message, category, *_a, **_k: print(f"warning: {message}", file=sys.stderr)
    try:
        return int(args.func(args))
    except (OSError, ValueError) as exc:  # DatasetFileError, MetaError and ConfigError are ValueErrors
        return report(exc)


if __name__ == "__main__":
    sys.exit(main())
