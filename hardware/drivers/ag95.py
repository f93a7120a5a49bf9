"""DH Robotics AG-95 two-finger gripper over Modbus RTU (pymodbus client).

Transport: a serial port (RS-485 adapter, e.g. ``/dev/ttyUSB0``) or ``tcp://host:port`` for RTU
frames tunnelled over TCP (the UR tool-flange RS-485 URCap exposes the tool port that way, and the
loopback tests use it too).  Reads use function 0x03 and writes 0x06, as in DH's examples.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

from hardware.drivers import ag95_registers as reg
from hardware.errors import DeviceNotFound, DriverError, SensorLost
from hardware.interfaces import GripState

STROKE_MM = 95.0  # AG-95 maximum opening


def make_modbus_client(port: str, baudrate: int = 115200, timeout_s: float = 0.5, **kwargs: Any) -> Any:
    """A pymodbus client speaking RTU framing on a serial port or a ``tcp://host:port`` tunnel."""
    from pymodbus import FramerType
    from pymodbus.client import ModbusSerialClient, ModbusTcpClient

    if port.startswith("tcp://"):
        host, _, p = port[len("tcp://"):].rpartition(":")
        if not host or not p.isdigit():
            raise ValueError(f"gripper.port: expected tcp://HOST:PORT, got {port!r}")
        return ModbusTcpClient(host, port=int(p), framer=FramerType.RTU, timeout=timeout_s, retries=1, **kwargs)
    # DH defaults: 115200 baud, 8 data bits, no parity, 1 stop bit.
    return ModbusSerialClient(port, framer=FramerType.RTU, baudrate=baudrate, bytesize=8, parity="N", stopbits=1,
                              timeout=timeout_s, retries=1, **kwargs)


def _unit_keyword(method: Callable[..., Any]) -> str:
    """pymodbus renamed ``slave=`` to ``device_id=`` during 3.x; accept both."""
    params = inspect.signature(method).parameters
    return "device_id" if "device_id" in params else "slave"


class AG95Gripper:
    """The AG-95 behind the Gripper interface.  ``opening`` 1.0 = fully open = raw 1000.

    ``open_raw`` says which raw position is fully open (1000 on DH grippers initialised with the
    default open direction; flip to 0 if your unit reports the opposite, see docs/hardware.md).
    """

    def __init__(self, client: Any, unit: int = 1, port: str = "?", poll_s: float = 0.02, open_raw: int = 1000,
                 position_tolerance: int = 15, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if open_raw not in (0, 1000):
            raise ValueError(f"gripper.open_raw: must be 0 or 1000, got {open_raw}")
        self.client = client
        self.unit = int(unit)
        self.port = port
        self.poll_s = poll_s
        self.open_raw = open_raw
        self.position_tolerance = position_tolerance
        self._clock, self._sleep = clock, sleep
        self._kw = _unit_keyword(client.read_holding_registers)

    @classmethod
    def connect(cls, port: str, unit: int = 1, baudrate: int = 115200, timeout_s: float = 0.5,
                **kwargs: Any) -> AG95Gripper:
        """Open the port and check that a gripper answers (reads the init state)."""
        client = make_modbus_client(port, baudrate, timeout_s)
        if not client.connect():
            raise DeviceNotFound(f"gripper.port: cannot open {port!r} (unplugged, wrong port or no permission)")
        g = cls(client, unit=unit, port=port, **kwargs)
        try:
            g.init_state()
        except (DriverError, SensorLost) as e:
            client.close()
            raise DeviceNotFound(f"gripper: no AG-95 answers at {port!r} unit {unit}: {e}") from e
        return g

    # --- raw register access -----------------------------------------------------------------
    def _check(self, what: str, rr: Any) -> Any:
        if rr is None or rr.isError():
            raise DriverError(f"AG-95 {what} at {self.port} unit {self.unit}: {rr}")
        return rr

    def read_register(self, address: int) -> int:
        from pymodbus.exceptions import ModbusException

        try:
            rr = self.client.read_holding_registers(address, count=1, **{self._kw: self.unit})
        except ModbusException as e:
            raise SensorLost(f"AG-95 read 0x{address:04X} at {self.port}: {e}") from e
        return int(self._check(f"read 0x{address:04X}", rr).registers[0])

    def write_register(self, address: int, value: int) -> None:
        from pymodbus.exceptions import ModbusException

        try:
            rr = self.client.write_register(address, int(value), **{self._kw: self.unit})
        except ModbusException as e:
            raise SensorLost(f"AG-95 write 0x{address:04X}={value} at {self.port}: {e}") from e
        self._check(f"write 0x{address:04X}={value}", rr)

    # --- Gripper interface ---------------------------------------------------------------------
    def init_state(self) -> int:
        return self.read_register(reg.INIT_STATE)

    def initialise(self, timeout_s: float = 10.0, full: bool = False) -> None:
        """Home the fingers (required after power-up before any motion)."""
        self.write_register(reg.INIT, reg.INIT_FULL if full else reg.INIT_NORMAL)
        deadline = self._clock() + timeout_s
        while self._clock() < deadline:
            if self.init_state() == 1:
                return
            self._sleep(self.poll_s)
        state = reg.INIT_STATE_NAMES.get(self.init_state(), "?")
        raise DriverError(f"AG-95 at {self.port}: initialisation did not finish in {timeout_s:g} s (state: {state})")

    def set_force(self, percent: float) -> None:
        lo, hi = reg.FORCE_RANGE
        if not lo <= percent <= hi:
            raise ValueError(f"AG-95 force: {percent} % outside {lo}..{hi} %")
        self.write_register(reg.FORCE, round(percent))

    def set_speed(self, percent: float) -> None:
        lo, hi = reg.SPEED_RANGE
        if not lo <= percent <= hi:
            raise ValueError(f"AG-95 speed: {percent} % outside {lo}..{hi} %")
        self.write_register(reg.SPEED, round(percent))

    def _to_raw(self, opening: float) -> int:
        raw = round(opening * 1000)
        return raw if self.open_raw == 1000 else 1000 - raw

    def _from_raw(self, raw: int) -> float:
        return (raw if self.open_raw == 1000 else 1000 - raw) / 1000.0

    def move_to(self, opening: float, wait: bool = True, timeout_s: float = 5.0) -> GripState:
        if not 0.0 <= opening <= 1.0:
            raise ValueError(f"AG-95 opening: {opening} outside 0..1")
        target = self._to_raw(opening)
        self.write_register(reg.POSITION, target)
        if not wait:
            return GripState.MOVING
        deadline = self._clock() + timeout_s
        while self._clock() < deadline:
            state = self.state()
            # Right after the write the status can still show the previous move's "reached":
            # only trust REACHED once the feedback is at the target.
            if state in (GripState.CAUGHT, GripState.DROPPED):
                return state
            if state == GripState.REACHED and abs(self.read_register(reg.POSITION_FEEDBACK) - target) <= \
                    self.position_tolerance:
                return state
            self._sleep(self.poll_s)
        raise DriverError(f"AG-95 at {self.port}: move to {opening:.3f} not finished in {timeout_s:g} s")

    def position(self) -> float:
        return self._from_raw(self.read_register(reg.POSITION_FEEDBACK))

    def width_mm(self) -> float:
        return self.position() * STROKE_MM

    def state(self) -> GripState:
        raw = self.read_register(reg.GRIP_STATE)
        try:
            return GripState(raw)
        except ValueError as e:
            raise DriverError(f"AG-95 at {self.port}: unknown grip state {raw}") from e

    def stop(self) -> None:
        """The map has no stop register: hold the fingers where they are by commanding the actual position."""
        self.write_register(reg.POSITION, self.read_register(reg.POSITION_FEEDBACK))

    def close(self) -> None:
        self.client.close()
