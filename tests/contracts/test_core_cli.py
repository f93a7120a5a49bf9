"""core.cli: every CLI's bad-input report is one ``error:`` line and exit code 2."""
from __future__ import annotations

import pytest

from core.cli import EXIT_BAD_INPUT, ArgumentParser, error_line, fail, one_line, report


def test_one_line_folds_whitespace_and_names_the_file_of_an_oserror() -> None:
    assert one_line(ValueError("a\n  b")) == "a b"
    assert one_line(FileNotFoundError(2, "No such file or directory", "x.json")) == "x.json: No such file or directory"
    assert one_line(OSError(18, "Invalid cross-device link", "a", None, "b")) == "a -> b: Invalid cross-device link"
    assert one_line(KeyError()) == "KeyError"


def test_report_and_fail_print_one_error_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert report("bad\nfield") == EXIT_BAD_INPUT == 2
    assert capsys.readouterr().err == "error: bad field\n"
    with pytest.raises(SystemExit) as exc:
        fail(ValueError("seed: must be >= 0"))
    assert exc.value.code == 2
    assert capsys.readouterr().err == "error: seed: must be >= 0\n"
    assert error_line("x") == "error: x"


def test_argument_parser_usage_error_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    p = ArgumentParser(prog="tool")
    p.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as exc:
        p.parse_args(["--n", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: tool: ") and err[0].endswith("(see tool --help)")
