"""The run log: one JSON file per finished step plus the images taken; a run resumes from it.

Layout under ``run.out_dir``::

    run.json                 config summary, start time, seed
    steps/NNN_<key>.json     {"key", "status", "started", "finished", "result"} written atomically
    images/<name>.png|.npy   every image the step took (RGB frames, depth, tactile frames)

A step whose JSON exists with status "done" is not run again on resume: its result is read back.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


class RunLog:
    def __init__(self, out_dir: str | Path, resume: bool = False) -> None:
        self.root = Path(out_dir)
        self.steps_dir = self.root / "steps"
        self.images_dir = self.root / "images"
        if not resume and self.steps_dir.exists() and any(self.steps_dir.glob("*.json")):
            raise FileExistsError(f"run.out_dir: {self.root} already holds a run; set run.resume=true or pick "
                                  "another run.out_dir")
        self.steps_dir.mkdir(parents=True, exist_ok=True)
        self.images_dir.mkdir(parents=True, exist_ok=True)
        self._done: dict[str, dict[str, Any]] = {}
        for p in sorted(self.steps_dir.glob("*.json")):
            rec = json.loads(p.read_text())
            if rec.get("status") == "done":
                self._done[rec["key"]] = rec
        self._counter = len(list(self.steps_dir.glob("*.json")))

    def write_run_info(self, info: dict[str, Any]) -> None:
        path = self.root / "run.json"
        runs = json.loads(path.read_text())["starts"] if path.exists() else []
        runs.append({"time": time.strftime("%Y-%m-%dT%H:%M:%S"), **_jsonable(info)})
        _atomic_write(path, json.dumps({"starts": runs}, indent=1))

    def done(self, key: str) -> bool:
        return key in self._done

    def result(self, key: str) -> Any:
        return self._done[key]["result"]

    def step(self, key: str, fn: Callable[[], Any]) -> Any:
        """Run ``fn`` unless ``key`` finished in an earlier run; log the result (or the failure)."""
        if key in self._done:
            return self._done[key]["result"]
        started = time.time()
        self._counter += 1
        path = self.steps_dir / f"{self._counter:03d}_{key.replace('/', '_')}.json"
        try:
            result = fn()
        except BaseException as e:
            _atomic_write(path, json.dumps({"key": key, "status": "failed", "started": started,
                                            "finished": time.time(), "error": f"{type(e).__name__}: {e}"}))
            raise
        rec = {"key": key, "status": "done", "started": started, "finished": time.time(), "result": _jsonable(result)}
        _atomic_write(path, json.dumps(rec, indent=1))
        self._done[key] = rec
        return rec["result"]

    def save_image(self, name: str, img: np.ndarray) -> str:
        """Write an RGB/grey image (.png) or any array (.npy); returns the path relative to the run."""
        if name.endswith(".npy"):
            np.save(self.images_dir / name, img)
        else:
            arr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if img.ndim == 3 else img
            if not cv2.imwrite(str(self.images_dir / name), arr):
                raise OSError(f"run log: cannot write image {self.images_dir / name}")
        return f"images/{name}"

    def load_image(self, rel: str) -> np.ndarray:
        p = self.root / rel
        if p.suffix == ".npy":
            return np.load(p)
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise FileNotFoundError(f"run log: {p} is missing (cannot resume this step)")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if img.ndim == 3 else img
