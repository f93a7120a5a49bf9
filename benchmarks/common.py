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
    out.write_text(json.dumps(payload, indent=2))
    return out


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
