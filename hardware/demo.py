"""`make demo`: the figure-12 loop end to end, on the simulated rig by default.

    python -m hardware.demo [--model SEG.onnx | --smoke | --oracle] [--material-model MAT.onnx]
                            [--contact-model UNET.onnx] [--models-dir models]
                            [--out DIR] [--seed N] [--resolution W H] ... [conf/rig.yaml overrides]

1. scene: the Blender generator renders one overhead image of one completely broken flat object
   (``python -m datagen.generate``, a subprocess: this package never imports bpy); the sim rig's
   table, GelSight contacts and ground truth come from that sample's meshes and poses;
2. models: exported ONNX files by path.  With no model flag, the learned segmenter, material
   classifier and contact U-Net of ``make models`` when ``models/manifest.yaml`` exists (``--models-dir``;
   each file's sha256 is checked against the manifest), else the labelled ORACLE (true instance masks,
   hardware.sim.oracle) so the demo runs in minutes on 2 cores; ``--oracle`` asks for the oracle
   explicitly; ``--smoke`` instead trains a tiny smoke TransFragNet for a bounded time on a small generated
   set, exports it (cached) and uses that — every output says which one ran (path + sha256);
3. the database gets the reference scan (the paper's first imaging pass, hardware.sim.oracle);
4. ``hardware.runtime.run`` on the rig built from conf/rig.yaml — the same call as
   ``python -m hardware.cli run``, so ``rig=real ...`` runs the same code on the real cell;
5. report: ``report.json`` + ``report.png`` in the run directory, scored against the simulator's
   ground truth (hardware.sim.report), and a one-screen summary.

Subprocesses (generator, training, export) are started with the interpreter running this module.

The module is ~570 lines because it is the demo's script, read top to bottom: option parsing, model selection,
the stages above in order, and the summary. Their machinery lives elsewhere (hardware.sim.indexing,
hardware.runtime, hardware.sim.report).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core import cli
from hardware.errors import RigConfigError, RigError

log = logging.getLogger("hardware.demo")
FLAT_KINDS = ("pane",)  # the rig places fragments in the table plane: only flat objects can be re-formed
SMOKE_RECIPE = 3  # bump when the smoke recipe changes: it is part of the cache key
ALL_KINDS = ("dish", "bowl", "cup", "beaker", "bottle", "test_tube", "wine_glass", "lid", "pane")


def _run(cmd: list[str], log_path: Path, what: str, timeout_s: float | None = None) -> float:
    """Run a subprocess with its output in ``log_path``; returns seconds; one-line error on failure."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    with open(log_path, "w") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        try:
            r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired as e:
            raise RuntimeError(f"{what}: timed out after {timeout_s:.0f} s (log: {log_path})") from e
    if r.returncode != 0:
        tail = log_path.read_text().strip().splitlines()[-3:]
        raise RuntimeError(f"{what}: exit {r.returncode} (log: {log_path}): {' | '.join(tail)}")
    return time.perf_counter() - t


def generator_args(out: Path, seed: int, resolution: tuple[int, int], samples: int, fragments: tuple[int, int],
                   kinds: Sequence[str], num_images: int = 1) -> list[str]:
    """Overrides of conf/dataset.yaml for the demo scene: one object, completely broken into ``fragments``
    pieces, all of them on the table, overhead camera.

    Every kind not asked for gets weight 0 (Hydra merges a dict override into the defaults, it
    does not replace them). The object is cut into MIN-MAX cells and the scene is drawn again until every
    piece is on the table (``fragments.require_complete``): with the dataset's 5-9 cells and at most 6
    pieces placed, 25 of 30 demo scenes (seeds 0-9, 100-119) left pieces off (under the 20 mm minimum,
    no free spot, or not drawn), and each piece whose mates all stayed off could not be placed by anyone."""
    weights = ",".join(f"{k}:{1.0 if k in kinds else 0.0}" for k in ALL_KINDS)
    return [f"num_images={num_images}", f"seed={seed}", f"resolution=[{resolution[0]},{resolution[1]}]",
            f"render.samples={samples}", f"fragments.per_image=[{fragments[0]},{fragments[1]}]",
            f"fracture.seed_count=[{max(fragments[0], 2)},{fragments[1]}]", "fragments.require_complete=true",
            "objects.per_scene=[1,1]", f"objects.kinds={{{weights}}}",
            "fracture.mode_weights={complete:1.0,partial:0.0}", "camera.mode_weights={overhead:1.0,oblique:0.0}",
            # Room for the pieces of one broken object: on the dataset's 0.2 x 0.15 m, 4 of 10 demo
            # tuning scenes (seeds 100-109) left 1-2 pieces off the table ("no free spot"), and their
            # mates could not be placed; here 2 of 10 lose one. The camera backs off to keep it in view.
            "placement.area=[0.26,0.2]",
            f"output_dir={out}", "prefetch=0"]


def generate_scene(out: Path, a: argparse.Namespace) -> float:
    cmd = [sys.executable, "-m", "datagen.generate",
           *generator_args(out, a.seed, tuple(a.resolution), a.samples, tuple(a.fragments), a.kinds)]
    return _run(cmd, out.parent / "logs" / "generate.log", "scene generation (datagen.generate)")


def smoke_model(a: argparse.Namespace, logs: Path) -> tuple[Path, dict[str, Any]]:
    """Train (or reuse from the cache) a tiny TransFragNet and export it.  A wiring check, not a detector."""
    key = hashlib.sha256(json.dumps([SMOKE_RECIPE, a.train_images, a.train_minutes, a.seed, a.train_resolution,
                                     a.kinds, a.train_args], sort_keys=True).encode()).hexdigest()[:12]
    root = Path(a.cache) / f"smoke_{key}"
    onnx, info_path = root / "export" / "model.onnx", root / "smoke.json"
    if onnx.is_file() and info_path.is_file():
        info = json.loads(info_path.read_text())
        info["cached"] = True
        return onnx, info
    t = time.perf_counter()
    data = root / "data"
    gen_s = _run([sys.executable, "-m", "datagen.generate",
                  *generator_args(data, a.seed + 1000, tuple(a.train_resolution), 8, tuple(a.fragments), a.kinds,
                                  a.train_images)], logs / "smoke_generate.log", "smoke training data")
    run_dir = root / "train"
    # lr 1e-3 (paper: 1e-4 over 100 epochs of 27K images): a few hundred steps must get somewhere.
    train_s = _run([sys.executable, "-m", "training.train", "experiment=smoke", f"data.root={data}",
                    f"seed={a.seed}", "logger=csv", "optim.lr=1e-3",
                    f"+trainer.max_time=00:00:{a.train_minutes:02d}:00", "trainer.max_epochs=1000",
                    "test_after_fit=false", f"hydra.run.dir={run_dir}",
                    # Lightning 2.6 refreshes last.ckpt only with a top-k save (the monitored metric
                    # improved): unmonitored, last.ckpt is the final weights (as in training/models_chain.py).
                    "callbacks.model_checkpoint.monitor=null", *a.train_args],
                   logs / "smoke_train.log", "smoke training (training.train)", timeout_s=a.train_minutes * 60 + 300)
    # last.ckpt: for a minutes-long run the latest weights are the best guess (val IoU on 1-2 images is noise)
    # and, unmonitored, they are what last.ckpt holds.
    ckpts = sorted((run_dir / "checkpoints").glob("*.ckpt"), key=lambda p: (p.name != "last.ckpt", p.name))
    if not ckpts:
        raise RuntimeError(f"smoke training: no checkpoint under {run_dir / 'checkpoints'}")
    exp_s = _run([sys.executable, "-m", "training.export", f"checkpoint={ckpts[0]}", f"out_dir={root / 'export'}",
                  f"hydra.run.dir={root / 'export' / 'hydra'}"], logs / "smoke_export.log", "export (training.export)")
    info = {"kind": "smoke", "note": "SMOKE TransFragNet: tiny network, minutes of CPU training on "
            f"{a.train_images} generated images; a wiring check, not the paper's detector",
            "checkpoint": str(ckpts[0]), "train_images": a.train_images, "train_minutes_cap": a.train_minutes,
            "seed": a.seed, "seconds": {"generate": round(gen_s, 1), "train": round(train_s, 1),
                                        "export": round(exp_s, 1), "total": round(time.perf_counter() - t, 1)}}
    info_path.write_text(json.dumps(info, indent=1))
    info["cached"] = False
    return onnx, info


def _overrides_kind(overrides: Sequence[str]) -> str:
    from hardware.config import compose_rig_config

    return str(compose_rig_config(overrides).rig.kind)


MODEL_FLAGS = {"segmenter": "model", "classifier": "material_model", "contact_unet": "contact_model"}
MANIFEST_MODELS = {"segmenter": "segmenter", "classifier": "material", "contact_unet": "contact_unet"}


def select_models(a: argparse.Namespace) -> dict[str, Any]:
    """Which models run: ``source`` oracle | flags | manifest, and for the manifest each model's path + sha256.

    The learned models of ``make models`` (``<models-dir>/manifest.yaml``) are the default when no model
    flag is given; ``--oracle`` (or ``--mask-noise-mm``, which degrades oracle masks) keeps the oracle.
    Fills ``a.model``, ``a.material_model`` and ``a.contact_model`` from the manifest."""
    explicit = bool(a.model or a.smoke or a.material_model or a.contact_model)
    if a.oracle and explicit:
        raise RigConfigError("--oracle: cannot be combined with --model, --smoke, --material-model or --contact-model")
    manifest = Path(a.models_dir) / "manifest.yaml"
    if a.oracle or explicit or a.mask_noise_mm > 0 or not manifest.is_file():
        return {"source": "oracle" if not explicit else "flags", "manifest": None}
    import yaml

    try:
        doc = yaml.safe_load(manifest.read_text())
        entries = {k: doc["models"][name] for k, name in MANIFEST_MODELS.items()}
    except (yaml.YAMLError, KeyError, TypeError) as e:
        raise RigConfigError(f"--models-dir: {manifest} is not a make models manifest ({cli.one_line(e)})") from None
    chosen: dict[str, Any] = {"source": "manifest", "manifest": str(manifest.resolve()), "preset": doc.get("preset"),
                              "label": doc.get("label")}
    for key, entry in entries.items():
        onnx = next((f for f in entry.get("files", []) if str(f.get("path", "")).endswith(".onnx")), None)
        if onnx is None:
            raise RigConfigError(f"--models-dir: {manifest}: models.{MANIFEST_MODELS[key]} lists no .onnx file")
        path = manifest.parent / onnx["path"]
        if not path.is_file():
            raise RigConfigError(f"--models-dir: {path} is missing (listed in {manifest}; rerun make models)")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest != onnx.get("sha256"):
            raise RigConfigError(f"--models-dir: {path}: sha256 {digest[:12]}... differs from {manifest} "
                                 f"({str(onnx.get('sha256'))[:12]}...); rerun make models")
        chosen[key] = {"path": str(path.resolve()), "sha256": digest}
        setattr(a, MODEL_FLAGS[key], str(path.resolve()))
    return chosen


def run_demo(a: argparse.Namespace) -> dict[str, Any]:
    from hardware.config import load_rig_config
    from hardware.perception.onnx_models import OnnxClassifier, OnnxSegmenter
    from hardware.rig import build_rig
    from hardware.runtime import run

    t0 = time.perf_counter()
    out = Path(a.out or f"outputs/demo/{time.strftime('%Y-%m-%d_%H-%M-%S')}").resolve()
    if (out / "rig" / "steps").exists():
        raise FileExistsError(f"--out: {out} already holds a demo run; pick another directory")
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    times: dict[str, float] = {}
    kind = _overrides_kind(a.overrides)
    sim = kind == "sim"
    chosen = select_models(a)  # before anything renders: a damaged models/ is one line now, not after the scene

    # 1. scene (sim only: the real rig has a real table)
    dataset = Path(a.dataset).resolve() if a.dataset else out / "scene"
    if sim and not a.dataset:
        log.info("1/5 scene: rendering with the Blender generator (seed %d) -> %s", a.seed, dataset)
        times["generate_scene"] = generate_scene(dataset, a)

    # 2. models
    if chosen["source"] == "manifest":
        seg_info: dict[str, Any] = {"kind": "learned", **chosen["segmenter"],
                                    "note": f"learned ({chosen['preset']} preset, {chosen['manifest']})"
                                    + (f": {chosen['label']}" if chosen["label"] else "")}
    elif a.model:
        seg_info = {"kind": "onnx", "path": str(Path(a.model).resolve())}
    elif a.smoke:
        log.info("2/5 models: SMOKE TransFragNet (trained here, cached in %s)", a.cache)
        t = time.perf_counter()
        path, seg_info = smoke_model(a, logs)
        seg_info["path"] = str(path)
        times["smoke_model"] = time.perf_counter() - t
    elif sim:
        seg_info = {"kind": "oracle"}
    else:
        raise RigConfigError("--model: the real rig needs an exported segmenter (--model SEG.onnx or --smoke)")
    overrides = [*a.overrides, f"run.out_dir={out / 'rig'}", f"run.seed={a.seed}"]
    if a.locating_grasp:
        overrides.append("run.locating_grasp=true")
    if sim:
        overrides.append(f"rig.sim.dataset={dataset}")
    for key, val in (("segmenter", seg_info.get("path")), ("classifier", a.material_model),
                     ("contact_unet", a.contact_model)):
        if val:
            overrides.append(f"models.{key}={Path(val).resolve()}")
    cfg = load_rig_config(overrides)
    # Models load before the rig connects, so a bad model file never leaves a real arm connected.
    segmenter: Any = OnnxSegmenter(cfg.models.segmenter) if cfg.models.segmenter else None
    classifier = OnnxClassifier(cfg.models.classifier) if cfg.models.classifier else None
    contact = None
    if cfg.models.contact_unet:
        from reassembly.tactile.learned_mask import OnnxContactSegmenter

        contact = OnnxContactSegmenter(cfg.models.contact_unet)
    if a.mask_noise_mm < 0 or not np.isfinite(a.mask_noise_mm):
        raise RigConfigError(f"--mask-noise-mm: must be a finite number >= 0, got {a.mask_noise_mm}")
    if a.mask_noise_mm > 0 and (not sim or segmenter is not None):
        raise RigConfigError("--mask-noise-mm: degrades the simulator's oracle masks only (no --model/--smoke, "
                             "rig=sim)")
    from hardware.sim.indexing import IndexConfig

    try:  # checked before the rig connects or anything is written
        from simworld.face_presses import FacePressConfig

        presses = None if a.index_press_noise is None else FacePressConfig(pose_noise_mm=a.index_press_noise[0],
                                                                           pose_noise_deg=a.index_press_noise[1])
        icfg = IndexConfig(mm_per_px=a.index_mm_per_px,
                           mask_noise_mm=a.mask_noise_mm if a.index_mask_noise_mm is None else a.index_mask_noise_mm,
                           press_intact=a.index_rim, stitch_presses=a.index_stitch, relief_draw=a.index_relief_draw,
                           presses=presses)
    except ValueError as e:
        raise RigConfigError(f"--index-mm-per-px / --index-mask-noise-mm / --index-relief-draw / "
                             f"--index-press-noise: {e}") from None
    match_cfg = match_config_from(a.match_set)  # refused here, before anything is indexed
    rig = build_rig(cfg)
    if segmenter is None:  # only reachable on the simulated rig
        from hardware.sim.oracle import ORACLE_NOTE, OracleSegmenter

        segmenter = OracleSegmenter.from_dataset(dataset, rig.world.scene.stem)
        seg_info["note"] = ORACLE_NOTE
        if a.mask_noise_mm > 0:
            from hardware.sim.noisy_masks import NoisyOracleSegmenter

            scene = rig.world.scene
            cam_mmpp = float(scene.cam_in_base[2, 3] * 1000.0 / scene.K[0, 0])  # at the table, image centre
            segmenter = NoisyOracleSegmenter.build(segmenter, a.mask_noise_mm, cam_mmpp,
                                                   np.random.default_rng([a.seed, 99]))
            seg_info.update(kind="oracle+noise", note=segmenter.note, mask_noise_mm=a.mask_noise_mm)
        log.warning("2/5 models: %s (pass --model SEG.onnx or --smoke for a network)", seg_info["note"])
    else:
        log.info("2/5 models: segmenter %s (%s)", cfg.models.segmenter, seg_info.get("note", "exported model"))

    # 3. stage 1 (index) on the sim rig: image every fragment at the indexing station, plan and press its
    # fracture edges, store mask + face patches + edge profile; on the real rig the database of earlier runs
    from reassembly.database import FragmentDB

    Path(cfg.database).parent.mkdir(parents=True, exist_ok=True)
    index_info: dict[str, Any] | None = None
    indexed: list[Any] = []
    if sim:
        from hardware.sim.indexing import index_scene, index_summary

        if Path(cfg.database).exists():
            raise FileExistsError(f"database: {cfg.database} already exists; the index stage needs a fresh one")
        t = time.perf_counter()
        log.info("3/5 stage 1 (index): imaging + edge sampling of every fragment (%.2f mm/px, mask noise %g mm)",
                 icfg.mm_per_px, icfg.mask_noise_mm)
        try:
            indexed = index_scene(rig.world.scene, cfg.database, np.random.default_rng([a.seed, 7]), icfg)
        except ValueError as e:  # a scene the index stage cannot work on (no fracture labels, unknown material)
            raise RigConfigError(f"stage 1 (index): {e}") from None
        times["stage1_index"] = time.perf_counter() - t
        index_info = {"mm_per_px": icfg.mm_per_px, "mask_noise_mm": icfg.mask_noise_mm,
                      "relief_draw": icfg.relief_draw,
                      "press_pose_noise": {"mm": icfg.press_model.pose_noise_mm,
                                           "deg": icfg.press_model.pose_noise_deg},
                      "intact_rim": "pressed" if icfg.presses_intact() else "as imaged", **index_summary(indexed),
                      "pose": "indexing station: each piece face up as in the intact object, seeded yaw "
                              f"(seed [{a.seed}, 7]); stage 2's scatter is the rendered scene's layout"}
        for r in index_info["fragments"]:
            log.info("  %s: coverage %.2f (planned %.2f), %d grasps + %d retouches, %.0f s rig time",
                     r["fragment"], r["measured_coverage"], r["planned_coverage"], r["grasps"],
                     r["retouch_presses"], r["rig_seconds"])
        log.info("3/5 stage 1: %d fragments, mean coverage %.2f, %d grasps, %.0f s rig time -> %s",
                 len(indexed), index_info["mean_coverage"], index_info["grasps"], index_info["rig_seconds"],
                 cfg.database)
    db = FragmentDB(cfg.database)

    # 4. the figure-12 loop
    log.info("4/5 rig (%s): observe, detect, grasp, sample, reconstruct, classify, database, plan, execute", kind)
    initial = {fid: f.pose.copy() for fid, f in rig.world.scene.fragments.items()} if sim else {}
    t = time.perf_counter()
    planner = None
    if a.plan == "oracle":
        if not sim:
            raise RigConfigError("--plan oracle: only the simulated rig knows the true placements")
        import cv2

        from hardware.sim.oracle import OraclePlanner

        inst = cv2.imread(str(dataset / "instances" / f"{rig.world.scene.stem}.png"), cv2.IMREAD_UNCHANGED)
        planner = OraclePlanner(rig.world.scene, inst)
        log.warning("4/5 %s", planner.note)
    elif a.plan == "stored":
        from hardware.planners import StoredDataPlanner

        planner = StoredDataPlanner(str(cfg.database), use_faces=not a.no_faces,
                                    match_config=match_cfg,
                                    **({"touch_align": None} if a.no_touch_align else {}))
        log.info("4/5 %s", planner.note)
    summary = run(rig, segmenter, classifier, db, contact=contact, planner=planner, use_touch=a.touch != "off",
                  plan_options={"selection": a.match_points, "register": a.touch != "fuse-noreg",
                                "anchor_vision": a.touch == "fuse-anchor"})
    times["rig_loop"] = time.perf_counter() - t

    # 5. report
    log.info("5/5 report: %s", "scored against the simulator's ground truth" if sim else "real rig: times only")
    report: dict[str, Any] = {
        "seed": a.seed, "rig": kind, "out_dir": str(out), "dataset": str(dataset) if sim else None,
        "segmenter": seg_info, "classifier": cfg.models.classifier, "contact_unet": cfg.models.contact_unet,
        "models": _models_report(chosen, seg_info, cfg),
        "generator": generator_args(dataset, a.seed, tuple(a.resolution), a.samples, tuple(a.fragments), a.kinds)
        if sim and not a.dataset else None,
        "index": index_info, "loop_summary": summary,
        "planner": {"kind": a.plan, "note": "ORACLE plan: ground-truth placements and faces, not the matcher"
                    if a.plan == "oracle" else planner.note if a.plan == "stored" else
                    f"reassembly matcher (this run's table-mm contours, touch: {a.touch}, "
                    f"matched points: {a.match_points or 'default'})"}}
    from hardware.sim.report import load_steps, step_times

    steps = load_steps(out / "rig")
    report["step_times"] = step_times(steps)
    if sim:
        report.update(_score(out, dataset, rig, steps, seg_info, initial, indexed))
    times["total"] = time.perf_counter() - t0
    report["phase_seconds"] = {k: round(v, 2) for k, v in times.items()}
    report["stages"] = _stage_times(times, report["step_times"], index_info, steps)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    return report


def _models_report(chosen: dict[str, Any], seg_info: dict[str, Any], cfg: Any) -> dict[str, Any]:
    """Which models ran, each with its path and sha256 (the oracle says so)."""
    def entry(path: Any) -> dict[str, Any] | None:
        if not path:
            return None
        return {"path": str(path), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}

    return {"source": chosen["source"], "manifest": chosen.get("manifest"), "preset": chosen.get("preset"),
            "label": chosen.get("label"),
            "segmenter": entry(seg_info.get("path")) or {"kind": seg_info["kind"], "note": seg_info.get("note")},
            "classifier": entry(cfg.models.classifier), "contact_unet": entry(cfg.models.contact_unet)}


def _stage_times(times: dict[str, float], steps: dict[str, dict[str, float]],
                 index_info: dict[str, Any] | None, run_steps: dict[str, Any] | None = None) -> dict[str, Any]:
    """The paper's four stages: compute seconds here, and the rig seconds the index stage would cost;
    stage 3 also counts its grasps (one sampling grasp per piece, a locating grasp with run.locating_grasp)."""
    from reassembly.edge_sampling import EdgeSamplingConfig

    def total(*keys: str) -> float:
        return round(sum(steps.get(k, {}).get("total_s", 0.0) for k in keys), 2)

    run_steps = run_steps or {}
    sampling = sum(k.startswith("sample/") for k in run_steps)
    locating = sum(k.startswith("locate/") and v.get("result", {}).get("pose") is not None
                   for k, v in run_steps.items())
    per_grasp = EdgeSamplingConfig().seconds_per_grasp

    return {
        "1_index": {"seconds": round(times.get("stage1_index", 0.0), 2),
                    "rig_seconds_assumed": index_info["rig_seconds"] if index_info else None,
                    "grasps": index_info["grasps"] if index_info else None},
        "2_scatter": {"seconds": round(times.get("generate_scene", 0.0), 2),
                      "note": "the scattered layout is the generator's render (its seed): a new pose per piece"},
        "3_find_identify": {"seconds": total("observe", "detect", "grasp", "locate", "sample", "reconstruct",
                                             "classify", "database"),
                            "sampling_grasps": sampling, "locating_grasps": locating,
                            "rig_seconds_assumed": round(per_grasp * (sampling + locating), 1)},
        "4_reassemble_place": {"seconds": total("plan", "execute"), "plan_seconds": total("plan")}}


def record_frame_errors(plan: dict[str, Any], indexed: list[Any]) -> dict[str, Any]:
    """The stored-data plan scored where it was made, between the index records (no camera, no rig):
    each record's placement against the truth relative to the anchor (``gt_pose``: index mm -> object mm).
    Says whether a miss comes from matching or from what follows it (identification, alignment, execution)."""
    from reassembly.geometry import transform_error

    rec = plan.get("record_plan") or {}
    gt = {r.id: (r.frag.gt_pose, r.contour_mm.mean(axis=0)) for r in indexed}
    rows = []
    for asm in rec.get("assemblies", []):
        A = gt.get(asm["anchor"])
        for p in asm["placements"]:
            if p["order"] == 0 or A is None or p["id"] not in gt:
                continue
            G, at = gt[p["id"]]
            rot, tr = transform_error(A[0] @ np.asarray(p["transform"]), G, at=at)
            rows.append({"record": p["id"], "rotation_deg": round(float(rot), 3), "translation_mm": round(float(tr), 3),
                         "within_tol": bool(tr < 1.0 and rot < 2.0)})
    n_expected = max(len(indexed) - len({r.frag.parent for r in indexed}), 0)
    ok = sum(r["within_tol"] for r in rows)
    placeable = placeable_records(indexed)
    return {"placed": len(rows), "expected": n_expected, "within_1mm_2deg": ok,
            "share_within_1mm_2deg": round(ok / n_expected, 4) if n_expected else None,
            # A piece none of whose mates is on the table cannot be placed by anyone (the generator drops
            # pieces under its 20 mm minimum): the largest group of true mates, less its anchor, per object.
            "placeable": placeable, "share_within_1mm_2deg_of_placeable": round(ok / placeable, 4) if placeable
            else None, "per_record": rows}


def placeable_records(indexed: list[Any]) -> int:
    """Per parent object, the largest connected group of records that share a break (truth), less one."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from simworld.scenes import true_neighbours

    total = 0
    for parent in sorted({str(r.frag.parent) for r in indexed}):
        frags = [r.frag for r in indexed if str(r.frag.parent) == parent]
        at = {f.id: k for k, f in enumerate(frags)}
        pairs = np.array([(at[a], at[b]) for a, b in true_neighbours(frags)], dtype=int).reshape(-1, 2)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(frags), len(frags)))
        _, label = connected_components(graph, directed=False)
        total += int(np.bincount(label).max()) - 1
    return total


def _score(out: Path, dataset: Path, rig: Any, steps: dict[str, Any], seg_info: dict[str, Any],
           initial: dict[str, np.ndarray], indexed: list[Any] | None = None) -> dict[str, Any]:
    import cv2

    from hardware.sim import report as rep

    scene = rig.world.scene
    instances = cv2.imread(str(dataset / "instances" / f"{scene.stem}.png"), cv2.IMREAD_UNCHANGED)
    det, det_to_gt, dets = rep.detection_metrics(out / "rig", steps, instances, scene)
    if seg_info["kind"] == "oracle":
        det["note"] = "oracle segmenter: detection scores are 1 by construction"
    res = {"detection": det, "detection_to_truth": det_to_gt,
           "material": rep.material_metrics(steps, det_to_gt, scene),
           "retrieval": rep.retrieval_metrics(steps, det_to_gt),
           "placement": rep.placement_metrics(steps, det_to_gt, scene),
           "execution": rep.execution_metrics(steps, det_to_gt, scene, initial),
           "contour": rep.contour_metrics(steps, det_to_gt, scene),
           "grasp_touch": rep.grasp_touch_metrics(steps, det_to_gt, scene)}
    plan_res = steps.get("plan", {}).get("result", {})
    if indexed and plan_res.get("planner") == "stored":
        res["matching_in_index_frame"] = record_frame_errors(plan_res, indexed)
        res["pairs"] = rep.pair_metrics(plan_res, {r.id: r.frag for r in indexed})
        res["alignment"] = rep.alignment_metrics(steps, det_to_gt, scene, initial,
                                                 {r.id: np.asarray(r.frag.gt_pose) for r in indexed})
    rgb = cv2.cvtColor(cv2.imread(str(out / "rig" / "images" / "observe_rgb.png")), cv2.COLOR_BGR2RGB)
    anchors = res["placement"]["anchors"]
    p = res["placement"]
    plan_kind = plan_res.get("planner") or ("oracle" if plan_res.get("note") else "matcher")
    title = [f"segmenter: {seg_info['kind']}, plan: {plan_kind}",
             f"placed {p['placed']}/{p['expected_placements']}, within 1 mm & 2 deg: {p['within_1mm_2deg']}",
             f"median error {p['median_translation_mm']} mm / {p['median_rotation_deg']} deg",
             f"turned over: {len(p['turned_over'])}; rig vs own plan {res['execution']['median_rms_mm']} mm RMS"]
    rep.render_report(out / "report.png", rgb, instances, dets, scene, anchors[0] if anchors else None, title,
                      errors=p["per_fragment"])
    if indexed:
        from hardware.sim.indexing import render_touched_arcs

        render_touched_arcs(out / "report.png", indexed)
    res["picture"] = str(out / "report.png")
    return res


def models_header(models: dict[str, Any] | None) -> list[str]:
    """The summary's lines naming the models that ran (path + sha256), or the oracle."""
    if not models:
        return []
    head = {"manifest": f"models: LEARNED, from {models['manifest']} (preset {models['preset']}"
                        + (f"; {models['label']})" if models["label"] else ")"),
            "flags": "models: given by flags", "oracle": "models: ORACLE segmenter (no learned models; --oracle or "
                                                          "no models/manifest.yaml)"}[models["source"]]
    lines = [head]
    for key in ("segmenter", "classifier", "contact_unet"):
        m = models.get(key)
        if m and "sha256" in m:
            lines.append(f"  {key}: {m['path']} sha256 {m['sha256']}")
    return lines


def format_summary(r: dict[str, Any]) -> str:
    """One screen of text."""
    seg = r["segmenter"]
    lines = ["=" * 78, f"transfrag demo  rig={r['rig']}  seed={r['seed']}  -> {r['out_dir']}",
             f"segmenter: {seg['kind'].upper()} - " + (seg.get("note") or str(seg.get("path"))),
             f"plan: {r['planner']['kind'].upper()} - {r['planner']['note']}",
             f"classifier: {r['classifier'] or 'none'}   contact U-Net: {r['contact_unet'] or 'none (threshold)'}"]
    lines[2:2] = models_header(r.get("models"))
    ix = r.get("index")
    if ix:
        lines.append(f"stage 1 index: {len(ix['fragments'])} fragments imaged at {ix['mm_per_px']} mm/px (mask noise "
                     f"{ix['mask_noise_mm']} mm), edge coverage mean {ix['mean_coverage']} min {ix['min_coverage']} "
                     f"({ix['fragments_at_80pct']} at >= 0.8), {ix['grasps']} grasps + {ix['retouch_presses']} "
                     f"retouches" + (f" + {ix['intact_grasps']} on the intact rim" if ix.get("intact_grasps") else "")
                     + f", {ix['rig_seconds']} s rig time (assumed)")
    st4 = r.get("stages")
    if st4:
        lines.append("stage seconds: " + ", ".join(f"{k} {v['seconds']}" for k, v in st4.items()))
        s3 = st4.get("3_find_identify", {})
        if s3.get("locating_grasps"):
            lines.append(f"stage 3 grasps: {s3['sampling_grasps']} sampling + {s3['locating_grasps']} locating, "
                         f"{s3['rig_seconds_assumed']} s rig time (assumed)")
    s = r["loop_summary"]
    lines.append(f"loop: {s['fragments']} fragments, {s['placed']} placed, {len(s['unplaced'])} unplaced by the "
                 f"plan, {len(s.get('not_caught', []))} not caught at pick, {s['refused_commands']} refused commands")
    if "detection" in r:
        d, m, q, p = r["detection"], r["material"], r["retrieval"], r["placement"]
        lines.append(f"detection: {d['detections']} det / {d['true_fragments']} true, mean IoU per fragment "
                     f"{d['mean_iou_per_fragment']}, foreground IoU {d['foreground_iou']}")
        lines.append("material: " + (f"accuracy {m['accuracy']} over {m['n']}" if m["evaluated"] else m["reason"]))
        lines.append(f"retrieval: Top-1 {q['top1']}  Top-3 {q['top3']}  over {q['n']}  {q['status_counts']}  "
                     f"fallback used {q['fallback_used']}")
        lines.append(f"placement: {p['placed']}/{p['expected_placements']} placed, median error "
                     f"{p['median_translation_mm']} mm / {p['median_rotation_deg']} deg")
        lines.append(f"  within 1 mm & 2 deg: {p['within_1mm_2deg']} (share {p['share_within_1mm_2deg']}); "
                     f"{len(p['mirrored_fragments'])} lie mirrored vs the anchor, share of the other "
                     f"{p['reachable_placements']}: {p['share_within_1mm_2deg_of_reachable']}")
        for row in p["per_fragment"]:
            lines.append(f"    {row['id']} (true {row['true']}): {row['translation_mm']:.2f} mm, "
                         f"{row['rotation_deg']:.2f} deg{', turned over' if row.get('turn_over') else ''}"
                         f"{', mirrored vs anchor' if row['mirrored_vs_anchor'] else ''}"
                         f" -> {'within' if row['within_tol'] else 'miss'}")
        mi = r.get("matching_in_index_frame")
        if mi:
            per = ", ".join(f"{x['record'][-3:]} {x['translation_mm']:.2f} mm {x['rotation_deg']:.2f} deg"
                            for x in mi["per_record"])
            lines.append(f"  matching alone (stored records vs truth): {mi['within_1mm_2deg']}/{mi['expected']} within "
                         f"1 mm & 2 deg ({mi.get('placeable')} placeable: a mate on the table), {per}")
        pm = r.get("pairs")
        if pm:
            lines.append(f"  pair scores: {pm['mates']} mates ({pm['mates_right']} matched right), {pm['strangers']} "
                         f"strangers; AUC {pm['auc_mates_vs_strangers']}, right mates only "
                         f"{pm['auc_right_mates_vs_strangers']}")
        al = r.get("alignment")
        if al and al["n"]:
            per = ", ".join(f"{x['record'][-3:]} {x['rms_mm']:.2f} mm {x['rotation_deg']:.2f} deg"
                            for x in al["per_fragment"])
            lines.append(f"  finding each piece from its record (camera + grasp centring vs truth): median RMS "
                         f"{al['median_rms_mm']} mm, {al['median_rotation_deg']} deg; {per}")
        e = r["execution"]
        lines.append(f"execution (rig vs its own plan): median RMS {e['median_rms_mm']} mm over {e['n']} placements")
        c = r.get("contour", {})
        if c.get("evaluated"):
            lines.append(f"contour vs true outline (median mm): touch {c['median_touch_mm']} vs vision "
                         f"{c['median_vision_on_touched_arc_mm']} on the touched arcs ({c['touch_length_mm']} of "
                         f"{c['outline_length_mm']} mm touched); whole vision outline {c['median_vision_mm']}")
    st = r["step_times"]
    lines.append("step seconds (total/count): " + ", ".join(f"{k} {v['total_s']:.1f}/{v['count']}"
                                                            for k, v in st.items() if k != "summary"))
    lines.append("phase seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in r["phase_seconds"].items()))
    lines.append(f"report: {r['out_dir']}/report.json" + (f", {r['picture']}" if r.get("picture") else ""))
    lines.append("=" * 78)
    return "\n".join(lines)


def match_config_from(items: Sequence[str]) -> Any:
    """``--match-set FIELD=VALUE`` items over the stored-data planner's MatchConfig
    (``planners.stored_match_config``); a field MatchConfig lacks, or a value of the wrong kind, is one line
    naming it."""
    from hardware.planners import stored_match_config
    from reassembly.matching.config import with_overrides

    try:
        return with_overrides(stored_match_config(), items)
    except ValueError as e:
        raise RigConfigError(f"--match-set: {e}") from None


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = cli.ArgumentParser(prog="python -m hardware.demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="conf/rig.yaml overrides, e.g. rig=real rig.arm.host=...")
    p.add_argument("--out", help="run directory (default outputs/demo/<time>)")
    p.add_argument("--seed", type=int, default=0, help="scene, rig and training seed")
    p.add_argument("--model", help="exported TransFragNet model.onnx (training/export.py)")
    p.add_argument("--smoke", action="store_true", help="no --model: train + export a smoke TransFragNet "
                   "instead of the oracle")
    p.add_argument("--oracle", action="store_true", help="the labelled oracle segmenter even when models/ holds "
                   "learned models (make models)")
    p.add_argument("--models-dir", default="models", help="where make models wrote manifest.yaml (used when no "
                   "model flag is given)")
    p.add_argument("--material-model", help="exported material classifier .onnx (training/export_material.py)")
    p.add_argument("--contact-model", help="exported tactile contact U-Net .onnx (training/train_tactile.py)")
    p.add_argument("--dataset", help="use this dataset root instead of rendering a scene")
    p.add_argument("--plan", choices=("stored", "match", "oracle"), default="stored",
                   help="stored: match on the index stage's stored outlines and face patches (the paper's "
                   "protocol); match: on this run's contours and its one grasp's touches; oracle: ground-truth "
                   "plan (sim only) to test frames, turn-over and execution apart from matching")
    p.add_argument("--no-faces", action="store_true", help="--plan stored without the face term (a control)")
    p.add_argument("--match-set", action="append", default=[], metavar="FIELD=VALUE",
                   help="--plan stored: a reassembly MatchConfig field for the record pairs, over the planner's "
                        "own (face_refine_by_misfit=true), e.g. face_refine_by_misfit=false (repeatable; ablations)")
    p.add_argument("--no-touch-align", action="store_true",
                   help="--plan stored: find each piece from its record by the camera alone, not refined onto the "
                        "sampling grasp's touches (a control)")
    p.add_argument("--locating-grasp", action="store_true",
                   help="--plan stored: one more grasp per piece at another angle before its sampling grasp, whose "
                        "touches fix where the piece lies (run.locating_grasp; hardware.locating)")
    p.add_argument("--mask-noise-mm", type=float, default=0.0,
                   help="degrade the oracle masks with exp5's smooth boundary noise of this size (mm)")
    p.add_argument("--index-mask-noise-mm", type=float, default=None,
                   help="mask noise of the index stage's images (default: --mask-noise-mm)")
    p.add_argument("--index-rim", choices=("auto", "press", "image"), default="auto",
                   help="the intact outline in stage 1: pressed like the fracture edges and fused (press), as the "
                        "index image shows it (image, the paper's protocol), or pressed only when the index image "
                        "is less accurate than a press (auto)")
    p.add_argument("--index-stitch", action="store_true",
                   help="stage 1's presses registered to each other where they overlap before they redraw the "
                        "outline and go into the face store (reassembly.press_stitching; off: no placement gain "
                        "measured on the tuning seeds)")
    p.add_argument("--index-mm-per-px", type=float, default=0.25, help="scale of the index stage's images")
    p.add_argument("--index-press-noise", type=float, nargs=2, default=None, metavar=("MM", "DEG"),
                   help="the simulated index presses' pose error (sd; default 0.3 mm 1.0 deg): a sensitivity of the "
                        "figures to the rig's precision; the outline fusion weighs the presses by it")
    p.add_argument("--index-relief-draw", type=int, default=0,
                   help="another draw of the simulated fracture faces' relief (0: the scene's own), to measure "
                        "how much a figure owes to one draw")
    p.add_argument("--touch", choices=("fuse", "fuse-noreg", "fuse-anchor", "off"), default="fuse",
                   help="side-press touch points in the contours: fused with the bounded pose correction "
                        "(default), fused as posed, fused and the vision outline shifted onto the touches, "
                        "or vision only")
    p.add_argument("--match-points", choices=("outline", "touch"), default=None,
                   help="points the matcher uses (default: hardware.planners.MATCH_SELECTION)")
    p.add_argument("--resolution", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    p.add_argument("--samples", type=int, default=16, help="Cycles samples of the scene render")
    p.add_argument("--fragments", type=int, nargs=2, default=[4, 6], metavar=("MIN", "MAX"))
    p.add_argument("--kinds", nargs="+", default=list(FLAT_KINDS), choices=ALL_KINDS,
                   help="object kinds to break (flat ones: the rig re-forms objects in the table plane)")
    p.add_argument("--train-images", type=int, default=12)
    p.add_argument("--train-resolution", type=int, nargs=2, default=[320, 240], metavar=("W", "H"))
    p.add_argument("--train-minutes", type=int, default=5, help="wall-clock cap of the smoke training")
    p.add_argument("--train-arg", dest="train_args", action="append", default=[],
                   help="extra training.train override (repeatable)")
    p.add_argument("--cache", default="outputs/demo_cache", help="where smoke models are cached")
    p.add_argument("-q", "--quiet", action="store_true")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    a = parse_args(argv)
    logging.basicConfig(level=logging.WARNING if a.quiet else logging.INFO, format="%(asctime)s %(message)s",
                        datefmt="%H:%M:%S")
    try:
        report = run_demo(a)
    except (RigError, RigConfigError, FileNotFoundError, FileExistsError, RuntimeError) as e:
        return cli.report(e)
    print(format_summary(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
