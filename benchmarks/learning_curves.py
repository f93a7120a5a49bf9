"""Learning curves against the clock: a metric (default val/iou) over wall-clock minutes, several runs side by side.

Issue 14 item 4 compares the segmenters on the same data and budget by val IoU against wall time. Every
training run logs ``time/wall_min`` beside its validation metrics (``training.wall_clock.WallClock``, carried
across a resume) into Lightning's CSV log; this reads those logs, writes the curves as JSON (machine, command,
each run's points, its best value and when it was reached) and draws them in one PNG.

    python benchmarks/learning_curves.py --run mobilenet=RUN_DIR --run efficientnet=RUN_DIR [--metric val/iou]
                                         [--name learning_curves_seg] [--out DIR]

``RUN_DIR`` is a training run's folder (its ``csv/metrics.csv``, or any ``metrics.csv`` below it) or the CSV
file itself. Writes ``<out>/<name>.json`` and ``<out>/<name>.png`` (default benchmarks/results/).
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, write_result  # noqa: E402

from core.cli import ArgumentParser, report  # noqa: E402

WALL = "time/wall_min"
_COLOURS = [(200, 90, 0), (60, 140, 60), (0, 0, 220), (150, 40, 150), (0, 140, 200), (90, 90, 90)]  # BGR


def metrics_csv(path: Path) -> Path:
    """The Lightning CSV log of a run folder (``csv/metrics.csv`` first), or ``path`` if it is one."""
    if path.is_file():
        return path
    if not path.is_dir():
        raise FileNotFoundError(f"--run: {path} is neither a run folder nor a metrics.csv")
    first = path / "csv" / "metrics.csv"
    if first.is_file():
        return first
    found = sorted(path.rglob("metrics.csv"))
    if not found:
        raise FileNotFoundError(f"--run: no metrics.csv under {path}")
    return found[0]


def read_curve(path: Path, metric: str) -> list[tuple[float, float]]:
    """(wall minutes, metric) for every CSV row that has both, in time order."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        cols = reader.fieldnames or []
        missing = [c for c in (metric, WALL) if c not in cols]
        if missing:
            raise ValueError(f"{path}: column(s) {missing} not in the log (has: {', '.join(cols)})")
        pts = []
        for row in reader:
            t, v = row.get(WALL, ""), row.get(metric, "")
            if t and v:
                t_f, v_f = float(t), float(v)
                if math.isfinite(t_f) and math.isfinite(v_f):
                    pts.append((t_f, v_f))
    return sorted(pts)


def summarise(points: list[tuple[float, float]]) -> dict:
    """Best value and when it was first reached, the last point, and the value at fixed clock marks."""
    if not points:
        return {"n_points": 0}
    t = np.array([p[0] for p in points])
    v = np.array([p[1] for p in points])
    k = int(np.argmax(v))
    marks = {}
    for m in (10, 30, 60, 120, 180):
        if t[-1] >= m:
            marks[f"best_by_{m}_min"] = float(v[t <= m].max()) if (t <= m).any() else None
    return {"n_points": len(points), "best": float(v[k]), "best_at_min": float(t[k]), "last": float(v[-1]),
            "last_at_min": float(t[-1]), **marks}


def plot(curves: dict[str, list[tuple[float, float]]], metric: str, path: Path, title: str) -> None:
    """Each run's metric against wall minutes, one colour each, with a legend; cv2 (no matplotlib here)."""
    import cv2

    w, h, m = 900, 520, 70
    img = np.full((h, w, 3), 255, np.uint8)
    pts_all = [p for c in curves.values() for p in c]
    x1 = max([p[0] for p in pts_all] + [1.0]) * 1.05
    y0 = min([p[1] for p in pts_all] + [0.0])
    y1 = max([p[1] for p in pts_all] + [1e-6]) * 1.05

    def px(x: float, y: float) -> tuple[int, int]:
        return int(m + x / x1 * (w - 2 * m)), int(h - m - (y - y0) / (y1 - y0) * (h - 2 * m))

    cv2.rectangle(img, (m, m), (w - m, h - m), (0, 0, 0), 1)
    for k in range(6):
        x, y = x1 * k / 5, y0 + (y1 - y0) * k / 5
        cv2.putText(img, f"{x:.0f}", (px(x, y0)[0] - 8, h - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.putText(img, f"{y:.2f}", (m - 40, px(0, y)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for i, (name, pts) in enumerate(curves.items()):
        colour = _COLOURS[i % len(_COLOURS)]
        if len(pts) > 1:
            cv2.polylines(img, [np.array([px(*p) for p in pts], np.int32)], False, colour, 2, cv2.LINE_AA)
        for p in pts[-1:]:
            cv2.circle(img, px(*p), 4, colour, -1)
        best = max(pts, key=lambda p: p[1]) if pts else None
        label = f"{name}: best {best[1]:.3f} at {best[0]:.0f} min" if best else f"{name}: no points"
        cv2.putText(img, label, (m + 10, m + 20 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(img, title, (m, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.putText(img, "wall-clock minutes of training", (w // 2 - 120, h - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (0, 0, 0), 1)
    cv2.putText(img, metric, (5, m - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    cv2.imwrite(str(tmp), img)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", default=[], metavar="NAME=DIR", help="a run to plot (repeat)")
    ap.add_argument("--metric", default="val/iou")
    ap.add_argument("--name", default="learning_curves", help="output file stem")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    if not a.run:
        return report("--run: give at least one NAME=DIR")
    curves, sources = {}, {}
    for spec in a.run:
        name, sep, folder = spec.partition("=")
        if not sep or not name:
            return report(f"--run {spec!r}: expected NAME=DIR")
        if name in curves:
            return report(f"--run {spec!r}: the name {name!r} is given twice")
        try:
            src = metrics_csv(Path(folder))
            curves[name] = read_curve(src, a.metric)
        except (FileNotFoundError, ValueError) as e:
            return report(str(e))
        sources[name] = str(src)
    summaries = {n: summarise(c) for n, c in curves.items()}
    figures = {"metric": a.metric, "clock": WALL,
               "runs": {n: {"source": sources[n], **summaries[n], "points": [list(p) for p in c]}
                        for n, c in curves.items()}}
    out = write_result(a.name, figures, a.out)
    png = out.with_suffix(".png")
    plot(curves, a.metric, png, f"{a.metric} against wall-clock time")
    for n, c in curves.items():
        s = summaries[n]
        print(f"{n}: {s['n_points']} points" + (f", best {s['best']:.3f} at {s['best_at_min']:.1f} min, last "
                                                f"{s['last']:.3f} at {s['last_at_min']:.1f} min" if c else ""))
    print(f"{out}\n{png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
