"""Crash-safe file writers.

Each writer puts the bytes into a hidden temp file in the destination directory, fsyncs it and
``os.replace``s it onto the final name. ``os.replace`` is atomic on POSIX and Windows within one
filesystem, so a reader (or a resumed run) sees either the old file, or the complete new one, never a
truncated one. A kill leaves at most a hidden temp file, which :func:`cleanup_partial` removes.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.writers.layout import TEMP_MARKER, TEMP_SUFFIX, DatasetFileError, is_temp_name


def _fsync_dir(directory: Path) -> None:
    # Persist the rename itself; without this a power loss can lose the new directory entry.
    # Not possible on Windows (directories cannot be opened), hence best effort.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def temp_path_for(path: str | Path) -> Path:
    """A fresh, unique temp file next to ``path`` (created empty, so two writers never share one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}{TEMP_MARKER}", suffix=TEMP_SUFFIX)
    os.close(fd)
    return Path(tmp)


def commit_temp(tmp: str | Path, path: str | Path) -> None:
    """Atomically move a finished temp file onto its final name (removing the temp on failure)."""
    try:
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(Path(path).parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; parent directories are created."""
    path = Path(path)
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"atomic_write_bytes: data for {path} must be bytes, got {type(data).__name__}")
    tmp = temp_path_for(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        # BaseException: a KeyboardInterrupt mid-write must not leave the temp file behind either.
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    commit_temp(tmp, path)
    return path


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write a text file atomically (``\\n`` line endings on every platform)."""
    return atomic_write_bytes(path, text.encode(encoding))


def _json_default(obj: Any) -> Any:
    # numpy scalars and arrays show up everywhere in meta (poses, seeds); store them as plain JSON.
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return obj.as_posix()
    if isinstance(obj, set | frozenset):
        return sorted(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serializable")


def to_json_text(obj: Any, *, sort_keys: bool = False, indent: int | None = 2) -> str:
    """Serialise ``obj`` as strict JSON (numpy types converted, NaN/inf rejected), newline-terminated."""
    try:
        text = json.dumps(
            obj, default=_json_default, sort_keys=sort_keys, indent=indent, allow_nan=False,
            ensure_ascii=False, separators=(",", ": ") if indent is not None else (",", ":"),
        )
    except ValueError as exc:  # allow_nan=False raises ValueError; other JSON readers reject NaN.
        raise ValueError(f"to_json_text: {exc} (NaN/inf cannot be stored in strict JSON)") from exc
    return text + "\n"


def atomic_write_json(path: str | Path, obj: Any, *, sort_keys: bool = False, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON atomically. numpy scalars/arrays and Paths are converted."""
    try:
        text = to_json_text(obj, sort_keys=sort_keys, indent=indent)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"atomic_write_json({path}): {exc}") from exc
    return atomic_write_text(path, text)


def encode_png(array: np.ndarray, *, what: str = "array", compression: int = 3) -> bytes:
    """PNG bytes of a uint8 gray/RGB/RGBA or uint16 gray image. Colour input is RGB(A) order."""
    if not isinstance(array, np.ndarray):
        raise TypeError(f"{what}: expected a numpy array, got {type(array).__name__}")
    arr = array
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.dtype == np.uint8:
        if arr.ndim == 3 and arr.shape[2] == 3:
            arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)  # cv2 writes BGR; callers give RGB
        elif arr.ndim == 3 and arr.shape[2] == 4:
            arr = cv2.cvtColor(arr, cv2.COLOR_RGBA2BGRA)
        elif arr.ndim != 2:
            raise ValueError(f"{what}: uint8 PNG must be (H, W), (H, W, 3) or (H, W, 4), got {array.shape}")
    elif arr.dtype == np.uint16:
        if arr.ndim != 2:
            raise ValueError(f"{what}: uint16 PNG must be single-channel (H, W), got shape {array.shape}")
    else:
        raise ValueError(f"{what}: PNG needs dtype uint8 or uint16, got {array.dtype}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{what}: cannot store an empty image of shape {array.shape}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr), [cv2.IMWRITE_PNG_COMPRESSION, compression])
    if not ok:
        raise ValueError(f"{what}: cv2 failed to encode PNG of shape {array.shape} dtype {array.dtype}")
    return buf.tobytes()


def atomic_save_png(path: str | Path, array: np.ndarray, *, compression: int = 3) -> Path:
    """Save a uint8 gray/RGB(A) or uint16 gray PNG atomically. RGB arrays are given in RGB order."""
    data = encode_png(array, what=f"atomic_save_png({path})", compression=compression)
    return atomic_write_bytes(path, data)


def atomic_save_npy(path: str | Path, array: np.ndarray) -> Path:
    """Save a numpy array (no pickles) as .npy atomically."""
    if not isinstance(array, np.ndarray):
        raise TypeError(f"atomic_save_npy({path}): expected a numpy array, got {type(array).__name__}")
    if array.dtype == object:
        raise ValueError(f"atomic_save_npy({path}): object arrays would need pickle; refusing")
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return atomic_write_bytes(path, buf.getvalue())


def atomic_link_or_copy(src: str | Path, dst: str | Path) -> bool:
    """Place a hard link (or, across filesystems, a copy) of ``src`` at ``dst`` atomically.

    Returns True when a hard link was made. The link goes to a temp name first so that ``dst`` never
    exists half-copied.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise DatasetFileError(f"atomic_link_or_copy: source file missing: {src}")
    if dst.exists() and os.path.samefile(src, dst):
        # Already a link to src; renaming another link onto it would be a silent no-op (POSIX
        # rename() with the same inode) and leave the temp name behind.
        return True
    tmp = temp_path_for(dst)
    os.unlink(tmp)  # os.link refuses to overwrite; we only wanted the unique name
    try:
        os.link(src, tmp)
        linked = True
    except OSError:
        linked = False
    if linked:
        commit_temp(tmp, dst)
        return True
    atomic_write_bytes(dst, src.read_bytes())
    return False


def cleanup_partial(root: str | Path) -> list[Path]:
    """Remove temp files left under ``root`` by a killed writer; returns what was removed.

    Only call this when no writer is running on ``root``: a live writer's temp file looks the same.
    """
    root = Path(root)
    removed: list[Path] = []
    if not root.is_dir():
        return removed
    for dirpath, _dirnames, filenames in os.walk(root):
        for name in filenames:
            if is_temp_name(name):
                p = Path(dirpath) / name
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
                    removed.append(p)
    return sorted(removed)

