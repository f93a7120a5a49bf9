"""The gripper is chosen by ``rig.gripper.driver`` from a registry (hardware.grippers)."""
from __future__ import annotations

from typing import Any

import pytest

from hardware.config import load_rig_config
from hardware.errors import RigConfigError
from hardware.grippers import create_gripper, gripper_drivers, register_gripper, unregister_gripper
from hardware.rig import build_rig
from hardware.sim.world import SimGripper


class DummyGripper(SimGripper):
    """The simulated gripper, recording what it was built with and every opening it was sent."""

    def __init__(self, world: Any, options: dict[str, Any]) -> None:
        super().__init__(world)
        self.options = options
        self.moves: list[float] = []

    def move_to(self, opening: float, wait: bool = True, timeout_s: float = 5.0) -> Any:
        self.moves.append(opening)
        return super().move_to(opening, wait, timeout_s)


def _dummy_options(g: Any) -> dict[str, Any]:
    return {"speed": g.get("speed", float, 50.0)}


@pytest.fixture
def dummy_driver():
    register_gripper("dummy", kinds=("sim",), check=_dummy_options)(lambda cfg, world: DummyGripper(world, cfg.options))
    yield "dummy"
    unregister_gripper("dummy")


def test_built_in_drivers_and_defaults(toy_dataset) -> None:
    assert {"ag95", "sim"} <= set(gripper_drivers())
    cfg = load_rig_config([f"rig.sim.dataset={toy_dataset}"])
    assert cfg.gripper.driver == "sim" and cfg.gripper.options == {}
    with build_rig(cfg) as rig:
        assert type(rig.raw_gripper) is SimGripper


def test_a_registered_dummy_runs_through_the_rig(dummy_driver, toy_dataset) -> None:
    cfg = load_rig_config([f"rig.sim.dataset={toy_dataset}", f"rig.gripper.driver={dummy_driver}",
                           "+rig.gripper.speed=30"])
    assert cfg.gripper.driver == "dummy" and cfg.gripper.options == {"speed": 30.0}
    with build_rig(cfg) as rig:
        assert isinstance(rig.raw_gripper, DummyGripper) and rig.raw_gripper.options == {"speed": 30.0}
        rig.gripper.initialise()  # through the safety envelope, as the runtime drives it
        rig.gripper.move_to(0.5)
    assert rig.raw_gripper.moves == [0.5]
    # The driver checks its own keys, and its errors name the field.
    with pytest.raises(RigConfigError, match=r"^rig\.gripper\.speed: expected float, got 'fast'$"):
        load_rig_config([f"rig.sim.dataset={toy_dataset}", f"rig.gripper.driver={dummy_driver}",
                         "+rig.gripper.speed=fast"])


def test_unknown_or_misplaced_drivers_are_refused(toy_dataset) -> None:
    with pytest.raises(RigConfigError, match=r"^rig\.gripper\.driver: unknown driver 'nope' \(registered: ag95, sim"):
        load_rig_config([f"rig.sim.dataset={toy_dataset}", "rig.gripper.driver=nope"])
    with pytest.raises(RigConfigError, match=r"^rig\.gripper\.driver: 'ag95' runs on rig=real, not rig=sim$"):
        load_rig_config([f"rig.sim.dataset={toy_dataset}", "rig.gripper.driver=ag95"])
    with pytest.raises(ValueError, match="registered twice"):
        register_gripper("sim")(lambda cfg, world: None)
    from hardware.config import GripperConfig

    with pytest.raises(RigConfigError, match="unknown driver 'gone'"):
        create_gripper(GripperConfig("gone"))
