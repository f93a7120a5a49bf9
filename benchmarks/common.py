"""Shared helpers of the benchmark scripts: machine description and JSON output."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from reassembly.metrics import roc_auc

# TRANSFRAG_BENCH_RESULTS redirects every output (tests use it so they never touch the committed results).
RESULTS = Path(os.environ.get("TRANSFRAG_BENCH_RESULTS") or Path(__file__).resolve().parent / "results")


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent, check=False).stdout.strip()
    except OSError:
        commit = ""
    return {"platform": platform.platform(), "python": sys.version.split()[0], "cpu": cpu,
            "cpu_count": os.cpu_count(), "commit": commit}


def write_result(name: str, figures: dict[str, Any], out_dir: Path | None = None) -> Path:
    """``<out_dir or RESULTS>/<name>.json`` with the machine, the command and the figures."""
    out_dir = Path(out_dir) if out_dir is not None else RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{name}.json"
    payload = {"benchmark": name, "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
               "command": " ".join([Path(sys.executable).name, *sys.argv]), "machine": machine(),
               "figures": figures}
    write_json_atomic(out, payload)
    return out


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write JSON beside ``path`` and move it in: an interrupted run leaves the old file, never half a new one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(payload, indent=2))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def source_fingerprint(*paths: str | Path) -> str:
    """sha256 over the Python sources under ``paths`` (folders or files, repository-relative) and this file.

    Part of a checkpoint's settings, so that checkpoints written by other code are recomputed, not reused.
    """
    import hashlib

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    found: set[Path] = {Path(__file__).resolve()}
    for p in paths:
        q = (root / p).resolve()
        found.update(q.rglob("*.py") if q.is_dir() else [q])
    files = sorted(found)
    for path in files:
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class ObjectParts:
    """Per-object checkpoints of a long benchmark, so that an interrupted run resumes where it stopped.

    Each finished object is written (atomically) as ``<dir>/<k>.json`` with the run's settings; a later
    run with the same settings takes it instead of recomputing. Objects draw from their own random streams,
    so a resumed run gives the figures an uninterrupted one would.
    """

    def __init__(self, folder: Path, settings: dict[str, Any], ignore: tuple[str, ...] = ()) -> None:
        self.folder = Path(folder)
        self.settings = json.loads(json.dumps(settings, default=str))
        self.ignore = tuple(ignore)  # settings not compared on load (e.g. "code": take checkpoints of other code)

    def load(self, k: int) -> tuple[dict[str, Any], np.ndarray | None] | None:
        path = self.folder / f"{k}.json"
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            return None  # not there, or unreadable: compute it again
        def kept(d: dict[str, Any]) -> dict[str, Any]:
            return {k: v for k, v in d.items() if k not in self.ignore}

        if kept(doc.get("settings") or {}) != kept(self.settings):
            return None
        tile = None
        if (self.folder / f"{k}.png").is_file():
            import cv2

            tile = cv2.imread(str(self.folder / f"{k}.png"), cv2.IMREAD_COLOR)
        return doc["entry"], tile

    def save(self, k: int, entry: dict[str, Any], tile: np.ndarray | None) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        if tile is not None:
            import cv2

            cv2.imwrite(str(self.folder / f"{k}.png"), tile)
        write_json_atomic(self.folder / f"{k}.json", {"settings": self.settings, "entry": entry})

    def clear(self) -> None:
        import shutil

        shutil.rmtree(self.folder, ignore_errors=True)


def verification_summary(assemblies: list, errors: dict[str, tuple[float, float]], rot_tol: float,
                         trans_tol: float) -> dict[str, Any]:
    """How far the planner's ``verified`` flag (placement on a consistent loop) can be trusted:
    placements (anchors excluded) with and without it, and the share of each within tolerance."""
    out: dict[str, Any] = {}
    for flag in (True, False):
        ps = [p for a in assemblies for p in a.placements[1:] if p.verified == flag and p.id in errors]
        ok = [errors[p.id][0] <= rot_tol and errors[p.id][1] <= trans_tol for p in ps]
        key = "verified" if flag else "unverified"
        out[key] = len(ps)
        out[f"{key}_within_tol"] = sum(ok) / len(ok) if ok else None
    return out


def parse_seeds(text: str) -> list[int]:
    """``0-4``, ``0,2,5`` or ``100-109,3``: the seeds in the order given, each once."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            lo, _, hi = part.partition("-")
            rng = range(int(lo), int(hi) + 1) if hi else [int(lo)]
        except ValueError:
            raise SystemExit(f"error: --seeds: {part!r} is not N or N-M") from None
        if hi and int(hi) < int(lo):
            raise SystemExit(f"error: --seeds: {part!r} has its end before its start")
        out += [s for s in rng if s not in out]
    if not out:
        raise SystemExit("error: --seeds: no seed given")
    return out


def bootstrap_share(per_cluster: dict[Any, tuple[int, int]], rng: np.random.Generator,
                    n_boot: int = 2000) -> list[float] | None:
    """95 % interval of a pooled share ((hits, n) per cluster: an object, a scene) from resampling clusters.

    None with fewer than two clusters: one scene says nothing about the spread between scenes."""
    keys = sorted(per_cluster)
    if len(keys) < 2:
        return None
    hits = np.array([per_cluster[k][0] for k in keys], float)
    n = np.array([per_cluster[k][1] for k in keys], float)
    boots = []
    for _ in range(n_boot):
        i = rng.integers(0, len(keys), len(keys))
        boots.append(hits[i].sum() / max(n[i].sum(), 1.0))
    return [float(x) for x in np.percentile(boots, [2.5, 97.5])]


def bootstrap_auc(pos: list[tuple[int, float]], neg: list[tuple[int, float]], rng: np.random.Generator,
                  n_boot: int = 1000) -> dict:
    """AUC with a 95 % interval from resampling objects (cluster bootstrap); items are (object, score)."""
    objs = sorted({o for o, _ in pos} | {o for o, _ in neg})
    pos_by = {o: [s for oo, s in pos if oo == o] for o in objs}
    neg_by = {o: [s for oo, s in neg if oo == o] for o in objs}
    point = roc_auc([s for _, s in pos], [s for _, s in neg])
    boots = []
    for _ in range(n_boot):
        pick = rng.choice(objs, len(objs), replace=True)
        p = [s for o in pick for s in pos_by[o]]
        n = [s for o in pick for s in neg_by[o]]
        if p and n:
            boots.append(roc_auc(p, n))
    lo, hi = (np.percentile(boots, [2.5, 97.5]) if boots else (float("nan"), float("nan")))
    return {"auc": point, "ci95": [float(lo), float(hi)], "n_pos": len(pos), "n_neg": len(neg)}


def compose_dataset_config(*overrides: str) -> dict:
    """conf/dataset.yaml composed with Hydra overrides, as a plain dict (the generator's own input)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    root = Path(__file__).resolve().parents[1]
    with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
        cfg = hydra_compose(config_name="dataset", overrides=list(overrides))
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain["assets_manifest"] = str(root / plain["assets_manifest"])
    return plain
