"""One exception type for bad tactile input, so CLIs can print a single line and exit."""

from __future__ import annotations


class TactileInputError(ValueError):
    """Raised for wrong shapes, unreadable files, mismatched frames or empty masks.

    The message always names the offending file or field, so it is useful on its own.
    """
