"""The one way every command-line entry point reports bad input: one ``error:`` line on stderr, exit 2.

A user who mistypes a path in a sweep of hundreds of jobs greps for ``error:``; each CLI printing its own
variant (or a traceback) makes that grep miss. Use :func:`fail` for a message, :func:`one_line` to turn an
exception into one, and :class:`ArgumentParser` so that argparse's usage errors read the same way.
"""
from __future__ import annotations

import argparse
import sys
from typing import NoReturn

EXIT_BAD_INPUT = 2


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line; an OSError names its file (and the second file of a rename)."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
        text = f"{where}: {exc.strerror}" if where is not None else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def error_line(message: str | BaseException) -> str:
    """``error: <message>`` with the message folded onto one line."""
    text = one_line(message) if isinstance(message, BaseException) else " ".join(str(message).split())
    return f"error: {text}"


def report(message: str | BaseException) -> int:
    """Print the one-line error to stderr and return the bad-input exit code (for ``return report(e)``)."""
    print(error_line(message), file=sys.stderr)
    return EXIT_BAD_INPUT


def fail(message: str | BaseException) -> NoReturn:
    """Print the one-line error to stderr and exit with the bad-input code."""
    report(message)
    sys.exit(EXIT_BAD_INPUT)


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one ``error:`` line (exit code 2) like every other bad input."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        fail(f"{self.prog}: {' '.join(message.split())} (see {self.prog} --help)")
