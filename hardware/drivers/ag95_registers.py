"""DH Robotics AG-95 Modbus-RTU register map (the DH "basic control" / "configuration" tables).

Sources and confidence are listed per address in docs/hardware.md.  The same map is used across
DH's PGC / PGE / CGC / RGI / AG grippers; the wire frames in DH's manual examples are reproduced
byte for byte by tests/hardware/test_hw_ag95_modbus.py.
"""

from __future__ import annotations

# Basic control (read/write holding registers; read back returns the current setting).
INIT = 0x0100  # write 0x01: initialise (home), 0xA5: full initialisation (re-calibrate stroke)
FORCE = 0x0101  # 20..100 (% of max gripping force)
POSITION = 0x0103  # 0..1000 (per mille of stroke); the fingers move immediately
SPEED = 0x0104  # 1..100 (% of max speed)

# Status (read only).
INIT_STATE = 0x0200  # 0 not initialised, 1 initialised, 2 initialising
GRIP_STATE = 0x0201  # 0 moving, 1 reached position, 2 object caught, 3 object dropped
POSITION_FEEDBACK = 0x0202  # actual position, 0..1000

# Configuration (written rarely; SAVE commits to flash).  Only documented, not used by the runtime.
SAVE = 0x0300  # write 1: save parameters to flash
INIT_DIRECTION = 0x0301  # 0: initialise by opening (default), 1: by closing
DEVICE_ADDRESS = 0x0302  # Modbus slave id 1..247 (default 1)
BAUD_RATE = 0x0303  # 0..5 = 115200, 57600, 38400, 19200, 9600, 4800 (default 0)
STOP_BITS = 0x0304  # 0: 1 stop bit, 1: 2 stop bits
PARITY = 0x0305  # 0 none, 1 odd, 2 even

INIT_NORMAL = 0x01
INIT_FULL = 0xA5

FORCE_RANGE = (20, 100)
SPEED_RANGE = (1, 100)
POSITION_RANGE = (0, 1000)

INIT_STATE_NAMES = {0: "not initialised", 1: "initialised", 2: "initialising"}
BAUD_RATES = (115200, 57600, 38400, 19200, 9600, 4800)
