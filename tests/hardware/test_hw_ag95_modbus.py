"""AG-95 driver against a pymodbus server simulating the gripper's registers (RTU over TCP, loopback)."""
from __future__ import annotations

import time

import pytest

pytest.importorskip("pymodbus")
pytest.importorskip("pymodbus.simulator", reason="the simulated gripper needs pymodbus' SimDevice (>= 3.10)")

from hardware.drivers import ag95_registers as reg  # noqa: E402
from hardware.drivers.ag95 import AG95Gripper  # noqa: E402
from hardware.errors import DeviceNotFound, DriverError  # noqa: E402
from hardware.interfaces import GripState  # noqa: E402
from hardware.sim.modbus_gripper import GripperModel, ModbusGripperServer  # noqa: E402


@pytest.fixture
def server():
    with ModbusGripperServer(GripperModel(object_raw=400), lifetime_s=20.0) as srv:
        yield srv


def _requests(srv: ModbusGripperServer) -> list[str]:
    return [f.hex(" ").upper() for d, f in srv.frames if d == "rx"]


def test_wire_frames_match_dh_manual_examples(server):
    g = AG95Gripper.connect(server.url)
    try:
        server.frames.clear()
        g.initialise(timeout_s=2.0)
        g.move_to(0.5)  # raw 500: DH's "set 500 per mille position" example
        g.set_speed(50)  # DH's "set 50 % speed" example
        g.position()
    finally:
        g.close()
    req = _requests(server)
    # Byte-for-byte the example frames of DH's Modbus-RTU manuals (address, function, register, value, CRC).
    assert "01 06 01 03 01 F4 78 21" in req  # write position 500
    assert "01 06 01 04 00 32 48 22" in req  # write speed 50 %
    assert "01 03 02 02 00 01 24 72" in req  # read actual position
    assert "01 06 01 00 00 01 49 F6" in req  # initialise (0x01)


def test_initialise_force_speed_position_and_states(server):
    g = AG95Gripper.connect(server.url)
    try:
        assert g.init_state() == 0
        g.initialise(timeout_s=2.0)
        assert g.init_state() == 1
        g.set_force(30)
        g.set_speed(100)
        assert g.read_register(reg.FORCE) == 30
        assert g.move_to(0.8) == GripState.REACHED
        assert g.position() == pytest.approx(0.8, abs=0.02)
        # Closing past the simulated object at raw 400 stops there and reports "caught".
        assert g.move_to(0.1) == GripState.CAUGHT
        assert g.position() == pytest.approx(0.4, abs=0.02)
        assert g.width_mm() == pytest.approx(0.4 * 95, abs=2)
        g.stop()
        assert g.read_register(reg.POSITION) == g.read_register(reg.POSITION_FEEDBACK)
    finally:
        g.close()


def test_device_rejects_out_of_range_and_driver_checks_first(server):
    g = AG95Gripper.connect(server.url)
    try:
        with pytest.raises(ValueError, match="force"):
            g.set_force(10)  # the driver refuses before sending
        n = len(server.model.writes)
        with pytest.raises(DriverError, match="0x0101"):
            g.write_register(reg.FORCE, 10)  # the simulated gripper answers with an exception response
        assert len(server.model.writes) == n + 1
        with pytest.raises(DriverError, match="read-only|0x0201"):
            g.write_register(reg.GRIP_STATE, 1)
    finally:
        g.close()


def test_move_times_out_when_not_initialised(server):
    g = AG95Gripper.connect(server.url)
    try:
        with pytest.raises(DriverError, match="not finished"):
            g.move_to(0.2, timeout_s=0.3)  # motion commands are ignored before initialisation
    finally:
        g.close()


def test_unplugged_port_is_one_line_error():
    with pytest.raises(DeviceNotFound) as e:
        AG95Gripper.connect("tcp://127.0.0.1:1", timeout_s=0.2)
    assert "\n" not in str(e.value) and "gripper" in str(e.value)


def test_server_stops_by_itself():
    srv = ModbusGripperServer(lifetime_s=0.3).start()
    t0 = time.monotonic()
    srv._thread.join(5.0)
    assert not srv._thread.is_alive() and time.monotonic() - t0 < 5.0
