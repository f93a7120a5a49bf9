"""The plumbing every training entry point shares (train, train_tactile, train_material).

Each entry point only says what is specific to its model, as a :class:`Recipe`: the module, its data
meta, the test report and the export after fitting. Config checks, seeding, output dir,
callbacks/loggers/trainer, the fit-test-export skeleton (:func:`fit`), run metadata, metric collection
and the one-line CLI error live here once.
"""
from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from core.cli import fail
from training.errors import TransFragInputError, check_postprocess, check_threshold

# Optimisers and schedulers each LightningModule's configure_optimizers accepts; checked up front because
# configure_optimizers only runs inside trainer.fit, after the data is loaded and the model is built.
_SEG_OPTIM = (("adam", "adamw"), (None, "none", "cosine", "cosine_time"))
_MATERIAL_OPTIM = (("adam",), (None, "none", "plateau"))
# Augmentation probabilities and [low, high] ranges, by key (shared by all data modules).
_PROB_KEYS = ("hflip", "vflip", "blur_p")
_RANGE_KEYS = {"crop_scale": (0.0, 1.0), "blur_sigma": (0.0, math.inf), "scale": (0.0, math.inf)}
_NONNEG_KEYS = ("rotation_deg", "brightness", "contrast", "saturation", "shear_deg")


def container(node: Any) -> Any:
    """Plain Python containers from a (resolved) config node; anything else is returned as is."""
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def pin_job_device(cfg: DictConfig) -> None:
    """In a parallel multirun, give job n the GPU job_devices[n % len]; must run before CUDA init."""
    devices = cfg.get("job_devices")
    if not devices or "CUDA_VISIBLE_DEVICES" in os.environ:
        return
    from hydra.core.hydra_config import HydraConfig

    num = HydraConfig.get().job.get("num", 0) or 0
    os.environ["CUDA_VISIBLE_DEVICES"] = str(list(devices)[int(num) % len(devices)])


def _num(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value))


def _int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _bad(key: str, value: Any, reason: str) -> TransFragInputError:
    shown = list(value) if isinstance(value, ListConfig) else value
    return TransFragInputError(f"{key}={shown!r}: {reason}")


def _check_augment(aug: Any, prefix: str) -> None:
    """Probabilities in [0, 1], magnitudes >= 0, ranges [low, high] with low <= high (nested groups too)."""
    if not isinstance(aug, DictConfig):
        return
    for key, value in aug.items():
        name = f"{prefix}.{key}"
        if isinstance(value, DictConfig):
            _check_augment(value, name)
        elif key in _PROB_KEYS and not (_num(value) and 0.0 <= value <= 1.0):
            raise _bad(name, value, "must be a probability in [0, 1]")
        elif key in _NONNEG_KEYS and not (_num(value) and value >= 0):
            raise _bad(name, value, "must be a finite number >= 0")
        elif key == "hue" and not (_num(value) and 0.0 <= value <= 0.5):
            raise _bad(name, value, "must lie in [0, 0.5]")
        elif key in _RANGE_KEYS:
            lo_ok, hi_ok = _RANGE_KEYS[key]
            if not (isinstance(value, Sequence | ListConfig) and len(value) == 2 and all(_num(v) for v in value)):
                raise _bad(name, value, "must be [low, high]")
            lo, hi = float(value[0]), float(value[1])
            if lo > hi:
                raise _bad(name, value, f"low {lo:g} > high {hi:g}")
            if not (lo_ok < lo and hi <= hi_ok):
                raise _bad(name, value, f"must lie in ({lo_ok:g}, {hi_ok:g}]")


def _check_model(model: Any) -> None:
    """Widths and rates of the network: a negative fpn_dim used to fail deep inside torch with a traceback."""
    for key, value in model.items():
        name = f"model.{key}"
        if (key.endswith("_dim") or key == "num_classes") and value is not None and not (_int(value) and value >= 1):
            raise _bad(name, value, "must be an integer >= 1")
        if key in ("decoder_dims", "hidden", "tactile_channels", "channels") and value is not None and not (
                isinstance(value, Sequence | ListConfig) and len(value) > 0 and all(_int(v) and v >= 1 for v in value)):
            raise _bad(name, value, "must be a non-empty list of integers >= 1")
        if key == "deform_impl" and value not in ("torchvision", "grid_sample"):
            raise _bad(name, value, "must be torchvision or grid_sample")
        if key == "deform_at" and value not in ("coarse", "fine"):
            raise _bad(name, value, "must be coarse (before each x2 step) or fine (after it)")
        if key == "width_mult" and not (_num(value) and value > 0):
            raise _bad(name, value, "must be a finite number > 0")
        if key == "dropout":
            rates = value if isinstance(value, Sequence | ListConfig) else [value]
            if not all(_num(r) and 0 <= r < 1 for r in rates):
                raise _bad(name, value, "must be rate(s) in [0, 1)")
    if model.get("name") == "material_fusion" and model.get("variant") not in ("fused", "visual", "tactile"):
        raise _bad("model.variant", model.get("variant"), "must be fused, visual or tactile")
    backbone = model.get("backbone")
    if backbone is not None:
        import timm

        if not timm.is_model(str(backbone)):
            raise _bad("model.backbone", backbone, "is not a timm model name")


def _check_loss(loss: Any) -> None:
    from training.losses import _LOSSES

    name = loss.get("name")
    if name not in _LOSSES:
        raise _bad("loss.name", name, f"must be one of {sorted(_LOSSES)}")
    # Only the chosen loss's parameters matter; the others stay sweepable placeholders.
    params = loss.get(name) if isinstance(loss.get(name), DictConfig) else loss
    for key in ("alpha", "beta", "smooth", "bce_weight", "dice_weight"):
        if key in params and not (_num(params[key]) and params[key] >= 0):
            raise _bad(f"loss.{name}.{key}", params[key], "must be a finite number >= 0")
    pw = params.get("pos_weight")
    if pw is not None and not (_num(pw) and pw > 0):
        raise _bad(f"loss.{name}.pos_weight", pw, "must be null or a finite number > 0")


def validate_config(cfg: DictConfig) -> None:
    """One-line errors for bad values, before anything is loaded, built, written or trained.

    Covers what every entry point shares (seed, optimiser, trainer epochs, data loader, augmentation,
    threshold and post-processing, model and loss names, data root) so that a negative lr or a swapped
    range fails now, not as a traceback inside ``trainer.fit`` or as a silently odd run.
    """
    seed = cfg.get("seed")
    if not (_int(seed) and 0 <= seed < 2**32):
        raise _bad("seed", seed, "must be an integer in [0, 2**32)")
    if "threshold" in cfg:
        check_threshold(cfg.threshold, "threshold")
    if isinstance(cfg.get("postprocess"), DictConfig):
        check_postprocess(dict(cfg.postprocess), "postprocess")
    for key in ("img_size", "visual_size", "tactile_size"):
        if key in cfg and not (_int(cfg[key]) and cfg[key] >= 16):
            raise _bad(key, cfg[key], "must be an integer >= 16 (pixels)")
    if "label_smoothing" in cfg and not (_num(cfg.label_smoothing) and 0 <= cfg.label_smoothing < 1):
        raise _bad("label_smoothing", cfg.label_smoothing, "must lie in [0, 1)")

    model = cfg.get("model") or {}
    from training.models import list_models

    if model.get("name") not in list_models():
        raise _bad("model.name", model.get("name"), f"must be one of {list_models()}")
    _check_model(model)
    names, scheds = _MATERIAL_OPTIM if model.get("name") == "material_fusion" else _SEG_OPTIM
    loss = cfg.get("loss")
    if loss is not None:
        _check_loss(loss)

    optim = cfg.get("optim") or {}
    if str(optim.get("name", "adam")).lower() not in names:
        raise _bad("optim.name", optim.get("name"), f"must be one of {list(names)}")
    if optim.get("scheduler") not in scheds:
        raise _bad("optim.scheduler", optim.get("scheduler"), f"must be one of {list(scheds)}")
    if optim.get("scheduler") == "cosine_time" and not (cfg.get("trainer") or {}).get("max_time"):
        raise _bad("optim.scheduler", "cosine_time", "needs trainer.max_time (the wall-clock budget it decays over)")
    if not (_num(optim.get("lr")) and optim.get("lr") > 0):
        raise _bad("optim.lr", optim.get("lr"), "must be a finite number > 0")
    wd = optim.get("weight_decay", 0.0)
    if not (_num(wd) and wd >= 0):
        raise _bad("optim.weight_decay", wd, "must be a finite number >= 0")
    for part, scale in (optim.get("lr_scale") or {}).items():
        if not (_num(scale) and scale > 0):
            raise _bad(f"optim.lr_scale.{part}", scale, "must be a finite number > 0")
    plateau = optim.get("plateau") or {}
    if "factor" in plateau and not (_num(plateau.factor) and 0 < plateau.factor < 1):
        raise _bad("optim.plateau.factor", plateau.factor, "must lie in (0, 1)")
    if "patience" in plateau and not (_int(plateau.patience) and plateau.patience >= 0):
        raise _bad("optim.plateau.patience", plateau.patience, "must be an integer >= 0")

    trainer = cfg.get("trainer") or {}
    max_epochs, max_steps = trainer.get("max_epochs"), trainer.get("max_steps", -1)
    if max_steps is not None and not (_int(max_steps) and (max_steps == -1 or max_steps >= 1)):
        raise _bad("trainer.max_steps", max_steps, "must be -1 (no limit) or an integer >= 1")
    if max_epochs is not None:
        # -1 is Lightning's "no epoch limit": only sensible with a step limit, else the run never ends.
        unlimited = max_epochs == -1 and _int(max_steps) and max_steps >= 1
        if not (_int(max_epochs) and (max_epochs >= 1 or unlimited)):
            raise _bad("trainer.max_epochs", max_epochs, "must be an integer >= 1 (or -1 with trainer.max_steps)")
    min_epochs = trainer.get("min_epochs")
    if min_epochs is not None:
        if not (_int(min_epochs) and min_epochs >= 0):
            raise _bad("trainer.min_epochs", min_epochs, "must be an integer >= 0")
        if _int(max_epochs) and max_epochs >= 1 and min_epochs > max_epochs:
            raise _bad("trainer.min_epochs", min_epochs, f"is greater than trainer.max_epochs={max_epochs}")

    data = cfg.get("data") or {}
    root = data.get("root")
    if root is None or str(root).strip() == "":
        raise _bad("data.root", root, "missing; give data.root=DIR")
    if not Path(str(root)).expanduser().is_dir():
        raise _bad("data.root", str(root), "directory does not exist")
    bs = data.get("batch_size")
    if bs is not None and not (_int(bs) and bs >= 1):
        raise _bad("data.batch_size", bs, "must be an integer >= 1")
    nw = data.get("num_workers")
    if nw is not None and not (_int(nw) and nw >= 0):
        raise _bad("data.num_workers", nw, "must be an integer >= 0")
    split = data.get("split")
    if split is not None and not (len(split) == 3 and all(_num(f) and f >= 0 for f in split)
                                  and abs(sum(split) - 1.0) < 1e-6):
        raise _bad("data.split", split, "must be three fractions >= 0 summing to 1")
    for key in ("tactile_dropout", "tactile_keep_fraction"):
        val = data.get(key)
        if val is not None and not (_num(val) and 0 <= val <= 1):
            raise _bad(f"data.{key}", val, "must lie in [0, 1]")
    _check_augment(data.get("augment"), "data.augment")
    ckpt = cfg.get("ckpt_path")
    if ckpt not in (None, "last") and not Path(str(ckpt)).expanduser().is_file():
        raise _bad("ckpt_path", ckpt, "no such checkpoint file (or use last)")


def prepare(cfg: DictConfig) -> Path:
    """Validate the config, pin the device, seed everything and create the run's output dir."""
    validate_config(cfg)
    pin_job_device(cfg)
    import lightning as L

    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def build_trainer(cfg: DictConfig):
    """Instantiate callbacks, loggers and the Lightning Trainer from their config groups."""
    from hydra.utils import instantiate

    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values() if c is not None]
    if not loggers:  # LearningRateMonitor needs a logger
        callbacks = [c for c in callbacks if type(c).__name__ != "LearningRateMonitor"]
    return instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)


def write_run_meta(out_dir: Path, cfg: DictConfig, data_meta: dict[str, Any]) -> None:
    (out_dir / "run_meta.json").write_text(json.dumps(
        {"seed": int(cfg.seed), "argv": sys.argv, "data": data_meta, "config": OmegaConf.to_container(cfg)},
        indent=2, default=str))


def is_fast_dev_run(cfg: DictConfig) -> bool:
    return bool(cfg.trainer.get("fast_dev_run", False))


def scalar_metrics(trainer) -> dict[str, float]:
    return {k: float(v) for k, v in trainer.callback_metrics.items() if getattr(v, "numel", lambda: 1)() == 1}


def best_checkpoint(trainer, cfg: DictConfig) -> str:
    """Path of the best checkpoint so far ('' under fast_dev_run, which saves none)."""
    if is_fast_dev_run(cfg) or not trainer.checkpoint_callback:
        return ""
    return trainer.checkpoint_callback.best_model_path or ""


def test_checkpoint(trainer, module, datamodule, checkpoint: str) -> dict[str, float]:
    """Test the given checkpoint (or the in-memory weights when it is '') with safe loading."""
    res = trainer.test(module, datamodule=datamodule, ckpt_path=checkpoint or None, weights_only=True)
    return {k: float(v) for k, v in (res[0] if res else {}).items()}


def write_metrics(out_dir: Path, metrics: dict[str, Any]) -> None:
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))


@dataclass(frozen=True)
class Recipe:
    """What one entry point adds to the shared skeleton of :func:`fit`.

    ``data_meta(cfg, datamodule)``: what inference needs to feed the network (stored in the checkpoint and
    run_meta.json). ``module(cfg, data_meta)``: the LightningModule. ``has_test(datamodule)``: whether the
    split left a test set. ``after_test(cfg, module, checkpoint, metrics, out_dir, data_meta)``: a report
    of the test (metrics already hold the test values). ``export(cfg, checkpoint, out_dir)``: the export
    after fit when the config asks for one, returning metrics to add.
    """

    data_meta: Callable[[DictConfig, Any], dict[str, Any]]
    module: Callable[[DictConfig, dict[str, Any]], Any]
    has_test: Callable[[Any], bool]
    # The contact U-Net has always tested under fast_dev_run too (on its in-memory weights).
    test_under_fast_dev_run: bool = False
    after_test: Callable[[DictConfig, Any, str, dict[str, float], Path, dict[str, Any]], None] | None = None
    export: Callable[[DictConfig, str, Path], dict[str, float]] | None = None


def fit(cfg: DictConfig, recipe: Recipe) -> dict[str, Any]:
    """Validate, seed, fit, test the best checkpoint and export it; returns the final metrics as floats.

    The data module is set up before the model is built so that a bad data dir fails early with one line;
    run_meta.json is written before fitting so that a crashed run still says what it was.
    """
    out_dir = prepare(cfg)
    from hydra.utils import instantiate

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")
    data_meta = recipe.data_meta(cfg, datamodule)
    module = recipe.module(cfg, data_meta)
    trainer = build_trainer(cfg)
    write_run_meta(out_dir, cfg, data_meta)
    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))

    metrics = scalar_metrics(trainer)
    fast = is_fast_dev_run(cfg)
    best = best_checkpoint(trainer, cfg)
    if cfg.get("test_after_fit") and recipe.has_test(datamodule) and (recipe.test_under_fast_dev_run or not fast):
        metrics.update(test_checkpoint(trainer, module, datamodule, best))
        if recipe.after_test is not None:
            recipe.after_test(cfg, module, best, metrics, out_dir, data_meta)
    if recipe.export is not None and best and not fast:  # fast_dev_run saves no checkpoint to export
        metrics.update(recipe.export(cfg, best, out_dir))
    write_metrics(out_dir, metrics)
    return metrics


def _one_line(e: BaseException) -> str:
    """The message of a refused run on one line.

    Hydra wraps an exception raised while building a config target (the data module's own one-line
    check, Lightning refusing ``trainer.accelerator=tpu``) in a multi-line InstantiationException; the
    cause's first line and the target are what the user needs.
    """
    from hydra.errors import InstantiationException

    if isinstance(e, InstantiationException):
        cause = e.__cause__
        if isinstance(cause, TransFragInputError | FileNotFoundError):
            return str(cause)
        head = str(e).strip().splitlines()[0] if str(e).strip() else "config"
        text = str(cause).strip().splitlines() if cause is not None else []
        return f"{head.rstrip(':')}: {text[0] if text else type(cause).__name__}"
    return str(e)


def _remove_empty_run_dir(cfg: DictConfig) -> None:
    """After a refused run, remove its output dir if Hydra's bookkeeping is all it holds."""
    from training.fileio import remove_run_dir_if_bare

    try:
        out = Path(str(cfg.paths.output_dir))
    except Exception:  # noqa: BLE001 - no resolvable output dir (e.g. outside Hydra): nothing to clean
        return
    remove_run_dir_if_bare(out)


def cli(run: Callable[[DictConfig], dict[str, Any]], cfg: DictConfig) -> float | None:
    """Run, turning bad input into a one-line error and exit 2; return the sweeper's metric."""
    from hydra.errors import InstantiationException

    try:
        metrics = run(cfg)
    except (TransFragInputError, FileNotFoundError, InstantiationException) as e:
        _remove_empty_run_dir(cfg)
        fail(_one_line(e))
    name = cfg.get("optimized_metric")
    return metrics.get(name) if name else None
