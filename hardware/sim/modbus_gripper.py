"""A simulated AG-95 on a real pymodbus server: RTU frames over TCP on 127.0.0.1.

Used by the driver tests and for developing without a gripper.  The register semantics follow
hardware.drivers.ag95_registers; the fingers move at a speed-dependent rate and stop on an
optional object (``object_raw``), which reports "caught".  The server thread always stops by
itself after ``lifetime_s`` so a failing test can never leave it running.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from dataclasses import dataclass, field

from hardware.drivers import ag95_registers as reg

_BLOCK_START = reg.INIT
_BLOCK_COUNT = reg.PARITY - reg.INIT + 1


@dataclass
class GripperModel:
    """Register state and a first-order finger motion (full stroke in ``stroke_time_s`` at 100 %)."""

    stroke_time_s: float = 0.3
    init_time_s: float = 0.05
    object_raw: int | None = None  # raw position where the fingers meet an object (closing only)
    values: dict[int, int] = field(default_factory=dict)
    writes: list[tuple[int, int]] = field(default_factory=list)
    _pos: float = 0.0
    _target: int = 0
    _t: float = field(default_factory=time.monotonic)
    _init_done_at: float | None = None
    _caught: bool = False

    def __post_init__(self) -> None:
        defaults = {reg.FORCE: 20, reg.SPEED: 100, reg.INIT_STATE: 0, reg.GRIP_STATE: 1, reg.DEVICE_ADDRESS: 1}
        for k, v in defaults.items():
            self.values.setdefault(k, v)

    def step(self, now: float) -> None:
        dt, self._t = now - self._t, now
        if self._init_done_at is not None and now >= self._init_done_at:
            self._init_done_at = None
            self.values[reg.INIT_STATE] = 1
            self._pos = self._target = 1000  # homed open (default init direction)
            self.values[reg.GRIP_STATE] = 1
        if self.values[reg.INIT_STATE] != 1:
            return
        rate = 1000.0 / self.stroke_time_s * self.values[reg.SPEED] / 100.0
        stop_at = self._target
        closing = self._target < self._pos
        if closing and self.object_raw is not None and self._target < self.object_raw <= self._pos:
            stop_at = self.object_raw
        delta = stop_at - self._pos
        self._pos += max(-rate * dt, min(rate * dt, delta))
        if abs(self._pos - stop_at) < 1e-6:
            self._caught = stop_at != self._target
            self.values[reg.GRIP_STATE] = 2 if self._caught else 1
        else:
            self.values[reg.GRIP_STATE] = 0
        self.values[reg.POSITION_FEEDBACK] = round(self._pos)

    def write(self, address: int, value: int, now: float) -> bool:
        """Apply a register write; False means the gripper rejects the value."""
        self.step(now)
        self.writes.append((address, value))
        if address == reg.INIT:
            if value not in (reg.INIT_NORMAL, reg.INIT_FULL):
                return False
            self.values[reg.INIT_STATE] = 2
            self._init_done_at = now + self.init_time_s
        elif address in (reg.FORCE, reg.SPEED):
            lo, hi = reg.FORCE_RANGE if address == reg.FORCE else reg.SPEED_RANGE
            if not lo <= value <= hi:
                return False
        elif address == reg.POSITION:
            if not reg.POSITION_RANGE[0] <= value <= reg.POSITION_RANGE[1]:
                return False
            if self.values[reg.INIT_STATE] == 1:  # motion commands are ignored before initialisation
                self._target = value
                self.values[reg.GRIP_STATE] = 0
        elif reg.INIT_STATE <= address <= reg.POSITION_FEEDBACK:
            return False  # status registers are read-only
        self.values[address] = value
        return True


class ModbusGripperServer:
    """pymodbus TCP server with RTU framing that serves a GripperModel; use as a context manager."""

    def __init__(self, model: GripperModel | None = None, unit: int = 1, lifetime_s: float = 30.0) -> None:
        self.model = model or GripperModel()
        self.unit = unit
        self.lifetime_s = lifetime_s
        self.port = _free_port()
        self.frames: list[tuple[str, bytes]] = []  # ("rx"|"tx", raw RTU frame) as seen by the server
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    async def _action(self, function_code: int, start_address: int, address: int, count: int,
                      current_registers: list[int], set_values: list[int] | None) -> object:
        from pymodbus.constants import ExcCodes

        now = time.monotonic()
        if set_values is not None:
            for i, v in enumerate(set_values):
                if not self.model.write(address + i, int(v), now):
                    return ExcCodes.ILLEGAL_VALUE
        else:
            self.model.step(now)
        for a, v in self.model.values.items():
            if 0 <= a - start_address < len(current_registers):
                current_registers[a - start_address] = v
        return None

    def _trace(self, sending: bool, data: bytes) -> bytes:
        self.frames.append(("tx" if sending else "rx", bytes(data)))
        return data

    async def _serve(self) -> None:
        from pymodbus import FramerType
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        device = SimDevice(id=self.unit, action=self._action,
                           simdata=[SimData(_BLOCK_START, count=_BLOCK_COUNT, values=0, datatype=DataType.REGISTERS)])
        server = ModbusTcpServer(device, framer=FramerType.RTU, address=("127.0.0.1", self.port),
                                 trace_packet=self._trace)
        await server.serve_forever(background=True)
        self._ready.set()
        deadline = time.monotonic() + self.lifetime_s
        try:
            while not self._stop.is_set() and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
        finally:
            await server.shutdown()

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as e:  # reported to the starting thread by start()
            self._error = e
            self._ready.set()

    def start(self) -> ModbusGripperServer:
        self._thread = threading.Thread(target=self._run, name="ag95-sim", daemon=True)
        self._thread.start()
        if not self._ready.wait(5.0) or self._error is not None:
            self.stop()
            raise RuntimeError(f"simulated AG-95 server did not start: {self._error}")
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def __enter__(self) -> ModbusGripperServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
