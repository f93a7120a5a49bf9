"""conf/rig.yaml composes for both rigs; every error is one line naming the field."""
from __future__ import annotations

import pytest

from hardware.config import load_rig_config
from hardware.errors import RigConfigError

REAL_OK = ["rig=real", "rig.arm.host=10.0.0.2", "rig.arm.observe_joints=[0,-1.5,1.5,-1.5,-1.5,0]",
           "rig.gripper.port=/dev/ttyUSB0", "rig.tactile.left.serial=2BG80H3X", "rig.tactile.right.serial=28J3CWXU",
           "rig.camera.serial=123"]


def _err(overrides: list[str]) -> str:
    with pytest.raises(RigConfigError) as e:
        load_rig_config(overrides)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_sim_and_real_compose():
    cfg = load_rig_config(["rig.sim.dataset=/data/x"])
    assert cfg.kind == "sim" and cfg.sim.dataset == "/data/x" and cfg.safety.max_gripper_force == 30.0
    real = load_rig_config(REAL_OK)
    assert real.kind == "real" and real.tactile["right"].serial == "28J3CWXU"
    assert real.gripper.driver == "ag95" and real.gripper.options["port"] == "/dev/ttyUSB0"
    assert real.calibration.endswith("rig_calibration.yaml")


def test_missing_fields_are_named():
    assert _err([]).startswith("rig.sim.dataset: missing")
    assert _err([o for o in REAL_OK if not o.startswith("rig.gripper.port")]).startswith("rig.gripper.port: missing")
    assert _err([o for o in REAL_OK if "right.serial" not in o]).startswith("rig.tactile.right.serial: missing")


def test_limits_and_values_checked():
    assert _err(["rig.sim.dataset=/x", "safety.workspace_min=[-0.4,-0.7,0.7]"]).startswith("safety.workspace_min[2]")
    assert _err(["rig.sim.dataset=/x", "safety.joint_min=[-1,-1,-1,-1,-1,7]"]).startswith("safety.joint_min[5]")
    assert _err(["rig.sim.dataset=/x", "motion.linear_speed=0.9"]).startswith("motion.linear_speed")
    assert _err(["rig.sim.dataset=/x", "motion.press_force=60"]).startswith("motion.press_force")
    assert _err(["rig.sim.dataset=/x", "safety.workspace_max=[1,2]"]).startswith("safety.workspace_max")
    assert _err([*REAL_OK, "rig.tactile.right.serial=2BG80H3X"]).startswith("rig.tactile.right.serial: same as left")
    assert _err([*REAL_OK, "rig.gripper.unit=300"]).startswith("rig.gripper.unit")
    assert _err(["rig.sim.dataset=/x", "rig.kind=mars"]).startswith("rig.kind")
    assert _err(["rig=nope"]).startswith("conf/rig.yaml:")


@pytest.mark.parametrize("override,key", [
    ("safety.max_linear_speed=inf", "safety.max_linear_speed"),  # issue 15: let a 50 m/s move through
    ("safety.max_tool_tilt_deg=nan", "safety.max_tool_tilt_deg"),  # issue 15: let an 80 deg tilt through
    ("safety.max_linear_accel=1e9", "safety.max_linear_accel"),
    ("safety.path_tolerance=nan", "safety.path_tolerance"),
    ("safety.joint_min=[-1,-1,-1,-1,-1,-40]", "safety.joint_min[5]"),
    ("safety.workspace_min=[-9,-0.7,0.0]", "safety.workspace_min[0]"),
])
def test_no_safety_limit_can_be_switched_off(override, key):
    assert _err(["rig.sim.dataset=/x", override]).startswith(f"{key}:")


def test_safety_limits_checked_without_the_config_too():
    from hardware.safety import SafetyLimits

    for kw in ({"max_linear_speed": float("inf")}, {"max_tool_tilt_deg": float("nan")},
               {"arm_max": (1.0, 1.0, float("inf"))}):
        with pytest.raises(ValueError, match=f"safety.{next(iter(kw))}"):
            SafetyLimits(**kw)


def test_registration_alignment_points_are_a_config_field():
    """The database step's contour resampling: 480 unless the optional ``registration:`` section says
    otherwise; checked like every other field."""
    assert load_rig_config(["rig.sim.dataset=/x"]).registration.align_points == 480
    assert load_rig_config(["rig.sim.dataset=/x", "+registration.align_points=160"]).registration.align_points == 160
    assert _err(["rig.sim.dataset=/x", "+registration.align_points=0"]) == (
        "registration.align_points: must be >= 1, got 0")
    assert _err(["rig.sim.dataset=/x", "+registration.n_points=160"]).startswith("registration.n_points: unknown key")


def test_value_messages_unchanged_by_core_validate():
    """hardware/config.py checks through core.validate; the one-line messages read as before."""
    assert _err(["rig.sim.dataset=/x", "run.seed=-1"]) == "run.seed: must be >= 0, got -1"
    assert _err(["rig.sim.dataset=/x", "+rig.camera.fps=0"]) == "rig.camera.fps: must be > 0, got 0"
    assert _err(["rig.sim.dataset=/x", "run.max_fragments=true"]) == "run.max_fragments: expected int, got True"
    assert _err(["rig.sim.dataset=/x", "rig.sim.world_in_base=[0,0,nan,0,0,0]"]) == (
        "rig.sim.world_in_base: expected 6 finite numbers, got [0, 0, nan, 0, 0, 0]")
    assert _err(["rig.sim.dataset=/x", "gripper_geometry.stroke_m=0.5"]) == (
        "gripper_geometry.stroke_m: must be finite, 0 < stroke <= 0.3 m, got 0.5")
    assert _err([*REAL_OK, "rig.gripper.open_raw=5"]) == "rig.gripper.open_raw: must be 0 or 1000, got 5"
