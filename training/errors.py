"""Errors that the CLIs print as a single line (no traceback): bad user input, not bugs."""
from __future__ import annotations


class TransFragInputError(ValueError):
    """A data directory, file or config field that cannot be used; the message names it."""


class UnsafeCheckpointError(TransFragInputError):
    """A checkpoint that would execute code (or needs arbitrary pickled objects) when loaded."""
