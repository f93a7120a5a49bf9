"""Gripper drivers by name: ``rig.gripper.driver`` picks one; a new driver registers itself here.

A driver is a factory ``build(cfg: GripperConfig, world) -> Gripper`` (``world``: the SimWorld on
``rig=sim``, None on the real rig) registered with :func:`register_gripper`, with the rig kinds it runs on
and an optional ``check(section) -> options`` that reads and checks its own keys of the ``rig.gripper``
section when the config is parsed (``section``: a ``hardware.config.Section``, whose errors name the
field). ``rig.build_rig`` calls :func:`create_gripper` and wraps the result in the safety envelope.

Built in: ``ag95`` (DH AG-95 over Modbus RTU, the default on ``rig=real``) and ``sim`` (the simulated
AG-95 of hardware/sim/world.py, the default on ``rig=sim``). Driver modules are imported only when a
gripper is built, so parsing a config loads no device library.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hardware.errors import RigConfigError
from hardware.interfaces import Gripper

if TYPE_CHECKING:  # config.py imports this module; the types are only for the signatures
    from hardware.config import GripperConfig, Section

GripperFactory = Callable[["GripperConfig", Any], Gripper]
OptionsCheck = Callable[["Section"], dict[str, Any]]

DEFAULT_DRIVER = {"real": "ag95", "sim": "sim"}


@dataclass(frozen=True)
class GripperDriver:
    name: str
    build: GripperFactory
    kinds: tuple[str, ...]  # the rig kinds it can run on ("real", "sim")
    check: OptionsCheck | None = None


_REGISTRY: dict[str, GripperDriver] = {}


def register_gripper(name: str, kinds: tuple[str, ...] = ("real",),
                     check: OptionsCheck | None = None) -> Callable[[GripperFactory], GripperFactory]:
    """Decorator adding a gripper factory to the registry under ``name``."""

    def deco(fn: GripperFactory) -> GripperFactory:
        if name in _REGISTRY:
            raise ValueError(f"gripper driver {name!r} registered twice")
        _REGISTRY[name] = GripperDriver(name, fn, tuple(kinds), check)
        return fn

    return deco


def unregister_gripper(name: str) -> None:
    """Remove a driver (tests that register a dummy one clean up with this)."""
    _REGISTRY.pop(name, None)


def gripper_drivers() -> list[str]:
    """Names accepted by ``rig.gripper.driver``."""
    return sorted(_REGISTRY)


def _lookup(name: str) -> GripperDriver:
    entry = _REGISTRY.get(name)
    if entry is None:
        raise RigConfigError(f"rig.gripper.driver: unknown driver {name!r} "
                             f"(registered: {', '.join(gripper_drivers())})")
    return entry


def gripper_driver(name: str, kind: str) -> GripperDriver:
    """The registered driver ``name`` for a rig of ``kind``, or a one-line RigConfigError."""
    entry = _lookup(name)
    if kind not in entry.kinds:
        raise RigConfigError(f"rig.gripper.driver: {name!r} runs on rig={'|'.join(entry.kinds)}, not rig={kind}")
    return entry


def create_gripper(cfg: GripperConfig, world: Any = None) -> Gripper:
    """The raw gripper of ``cfg.driver`` (not yet behind the safety envelope)."""
    return _lookup(cfg.driver).build(cfg, world)


# --- built-in drivers -------------------------------------------------------------------------------
def _ag95_options(g: Section) -> dict[str, Any]:
    opts = {"port": g.get("port", str, None, required=True), "unit": g.get("unit", int, 1),
            "baudrate": g.get("baudrate", int, 115200), "open_raw": g.get("open_raw", int, 1000)}
    if not 1 <= opts["unit"] <= 247:
        raise RigConfigError(f"rig.gripper.unit: Modbus id must be 1..247, got {opts['unit']}")
    if opts["open_raw"] not in (0, 1000):
        raise RigConfigError(f"rig.gripper.open_raw: must be 0 or 1000, got {opts['open_raw']}")
    if opts["baudrate"] <= 0:
        raise RigConfigError(f"rig.gripper.baudrate: must be > 0, got {opts['baudrate']}")
    return opts


@register_gripper("ag95", kinds=("real",), check=_ag95_options)
def _ag95(cfg: GripperConfig, world: Any) -> Gripper:
    from hardware.drivers.ag95 import AG95Gripper

    o = cfg.options
    return AG95Gripper.connect(o["port"], o["unit"], o["baudrate"], open_raw=o["open_raw"])


@register_gripper("sim", kinds=("sim",))
def _sim(cfg: GripperConfig, world: Any) -> Gripper:
    from hardware.sim.world import SimGripper

    return SimGripper(world)
