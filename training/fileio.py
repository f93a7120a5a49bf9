"""Checked, atomic writers for the training CLIs' result files.

``cv2.imwrite`` returns False instead of raising, and a plain ``write_text`` that dies half-way
leaves a truncated file that looks like a result. Every result file therefore goes through a
temporary file in the same folder, is renamed into place only once complete, and any failure
becomes one :class:`TransFragInputError` line naming the file.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from training.errors import TransFragInputError


def _reason(e: OSError) -> str:
    return e.strerror or type(e).__name__


def ensure_dir(path: str | Path, flag: str) -> tuple[Path, bool]:
    """Create the output folder ``path`` (and parents); returns it and whether it was created now.

    ``flag`` names the option in the error (``--out``, ``out_dir=``), e.g. when the path or one of its
    parents is a regular file, or the parent is not writable.
    """
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise TransFragInputError(f"{flag} {p}: exists and is not a directory")
    existed = p.is_dir()
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TransFragInputError(f"{flag} {p}: cannot create the folder ({_reason(e)})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise TransFragInputError(f"{flag} {p}: folder is not writable")
    return p, not existed


def remove_if_empty(path: Path) -> None:
    """Remove a folder this run created when nothing ended up in it (a failed run leaves no trace)."""
    with contextlib.suppress(OSError):
        path.rmdir()


def remove_run_dir_if_bare(path: str | Path) -> None:
    """Remove a Hydra run dir that holds nothing but Hydra's own bookkeeping (``.hydra/``, ``*.log``).

    Hydra creates it before the config is even looked at; a refused command should not leave a run
    folder that looks like a run. A dir with anything else in it (a resumed run's checkpoints, a
    user's files) is kept.
    """
    out = Path(path)
    if not out.is_dir():
        return
    entries = list(out.iterdir())
    if all((p.name == ".hydra" and p.is_dir()) or (p.suffix == ".log" and p.is_file()) for p in entries):
        shutil.rmtree(out, ignore_errors=True)


def _tmp_path(final: Path) -> Path:
    fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    return Path(name)


def stage_bytes(final: str | Path, data: bytes) -> Path:
    """Write ``data`` to a temporary sibling of ``final`` and return it (rename it with :func:`commit`)."""
    final = Path(final)
    try:
        tmp = _tmp_path(final)
    except OSError as e:
        raise TransFragInputError(f"{final}: cannot write ({_reason(e)})") from None
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        discard(tmp)
        raise TransFragInputError(f"{final}: cannot write ({_reason(e)})") from None
    return tmp


def commit(tmp: Path, final: str | Path) -> None:
    """Rename a staged file into place (atomic on one file system)."""
    try:
        os.replace(tmp, final)
    except OSError as e:
        discard(tmp)
        raise TransFragInputError(f"{final}: cannot write ({_reason(e)})") from None


def discard(*paths: Path) -> None:
    for p in paths:
        with contextlib.suppress(OSError):
            p.unlink()


def write_bytes(path: str | Path, data: bytes) -> None:
    """Atomic, checked write of ``data`` to ``path``."""
    commit(stage_bytes(path, data), path)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def json_text(obj: Any, what: str, **kwargs: Any) -> str:
    """``json.dumps`` whose failure (an object JSON cannot hold) names the file it was meant for."""
    try:
        return json.dumps(obj, **kwargs)
    except (TypeError, ValueError) as e:
        raise TransFragInputError(f"{what}: cannot be written as JSON ({e})") from None


def write_json(path: str | Path, obj: Any, **kwargs: Any) -> None:
    write_text(path, json_text(obj, str(path), **kwargs))


def encode_image(path: str | Path, image: np.ndarray) -> bytes:
    """PNG/JPEG bytes of ``image`` for ``path``'s extension; cv2 reports failure by a flag, checked here."""
    import cv2

    ext = Path(path).suffix or ".png"
    try:
        ok, buf = cv2.imencode(ext, np.ascontiguousarray(image))
    except cv2.error as e:
        raise TransFragInputError(f"{path}: cannot encode the image ({str(e).strip().splitlines()[-1]})") from None
    if not ok:
        raise TransFragInputError(f"{path}: cannot encode the image as {ext}")
    return buf.tobytes()


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Atomic, checked image write (``cv2.imwrite`` only returns False on failure)."""
    write_bytes(path, encode_image(path, image))


@contextlib.contextmanager
def staging_dir(out: Path, created: bool) -> Iterator[Path]:
    """A hidden folder inside ``out`` to build several result files in; removed whatever happens.

    On an error the folder goes, and so does ``out`` itself when this run created it and it is empty.
    """
    try:
        stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    except OSError as e:
        raise TransFragInputError(f"{out}: cannot write ({_reason(e)})") from None
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created:
            remove_if_empty(out)
        raise
    shutil.rmtree(stage, ignore_errors=True)


def publish(stage: Path, out: Path, names: list[str]) -> None:
    """Move ``names`` from ``stage`` into ``out`` in order (put the file that certifies the others last)."""
    for name in names:
        try:
            os.replace(stage / name, out / name)
        except OSError as e:
            raise TransFragInputError(f"{out / name}: cannot write ({_reason(e)})") from None
