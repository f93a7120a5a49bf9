"""Exceptions of the rig.  Messages are one line and name the device or config field at fault."""

from __future__ import annotations


class RigError(RuntimeError):
    """Base class of every rig failure; the runtime stops the rig safely on any of them."""


class SafetyViolation(RigError):
    """A command outside the safety envelope; it was refused and never reached a driver."""


class DeviceNotFound(RigError):
    """A configured device is unplugged, or the one found is not the one configured."""


class SensorLost(RigError):
    """A sensor stopped delivering data (cable pulled, timeout, read error)."""


class DriverError(RigError):
    """A driver-level failure (bad response, refused command, communication error)."""


class RigConfigError(ValueError):
    """An invalid rig configuration; the message starts with the dotted field name."""


class ModelFileError(RigConfigError):
    """A ``models.*`` file that is missing, not an ONNX model, or not the model the key expects."""
