"""``datagen`` command: verify, preview, export to the authors' layout, merge shards, finalise.

Rendering itself is the Hydra app ``python -m datagen.generate`` (``make dataset``), so that
every parameter can be overridden and swept; these are the small tools around it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _verify(args: argparse.Namespace) -> int:
    from datagen.writers.verify import verify_dataset

    problems = verify_dataset(args.dir)
    for p in problems:
        print(p)
    print(f"{args.dir}: {'OK' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


def _preview(args: argparse.Namespace) -> int:
    from datagen.writers.preview import write_preview

    out = write_preview(args.dir, args.out, max_images=args.max_images)
    print(out)
    return 0


def _export(args: argparse.Namespace) -> int:
    from datagen.writers.authors_layout import export_authors_layout

    print(export_authors_layout(args.dir, args.out))
    return 0


def _merge(args: argparse.Namespace) -> int:
    from datagen.pipeline import finalize
    from datagen.writers.merge import merge_shards

    shards = args.shards or sorted((args.out / "shards").glob("shard_*"))
    if not shards:
        print(f"error: no shards given and none under {args.out / 'shards'}", file=sys.stderr)
        return 2
    root = merge_shards([Path(s) for s in shards], args.out)
    finalize(root)
    print(root)
    return 0


def _finalize(args: argparse.Namespace) -> int:
    from datagen.pipeline import finalize

    finalize(args.dir)
    print(args.dir)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="datagen", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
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
    try:
        return int(args.func(args))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
