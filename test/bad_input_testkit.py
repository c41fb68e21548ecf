"""The contract every command-line tool keeps on bad input, checked in one place.

The ``test_bad_inputs_*`` suites are tables of :class:`BadInput` cases: each builds a
damaged file (or argument) in a temporary folder and names what the error must mention.
:func:`assert_refused` runs the tool's ``main`` in process and checks the contract:

- exit status 2;
- exactly one ``error:`` line, and it names the file (or argument) at fault;
- no traceback;
- nothing written under the output path that looks like a result.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

# What a tool leaves behind when it "succeeds": bags, tables, plots, poses, checkpoints.
RESULT_SUFFIXES = {".json", ".txt", ".png", ".pt", ".mcap", ".db3", ".npz", ".yaml", ".csv"}
ERROR_LINE = re.compile(r"(^|\s|\])error:", re.IGNORECASE)


@dataclass(frozen=True)
class BadInput:
    """One damaged input: ``build(tmp)`` writes it and returns the tool's argv.

    ``names`` is the text the error line must contain (a file name or an argument);
    ``out`` is the path, relative to ``tmp``, where no result may appear.
    """

    id: str
    build: Callable[[Path], list[str]]
    names: str
    out: str = "out"


def run_main(main: Callable[[list[str]], int], argv: list[str]) -> int:
    """Exit status of ``main(argv)``; argparse's ``SystemExit`` becomes its code."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else 1


def result_files(out: Path) -> list[Path]:
    """Files under ``out`` that look like a result (an empty ``out`` is fine)."""
    if out.is_file():
        return [out]
    if not out.exists():
        return []
    return [p for p in out.rglob("*") if p.is_file() and p.suffix.lower() in RESULT_SUFFIXES]


def assert_refused(
    main: Callable[[list[str]], int],
    case: BadInput,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> str:
    """Run ``case`` through ``main`` and check the bad-input contract; return the error line."""
    argv = case.build(tmp_path)
    capsys.readouterr()
    status = run_main(main, argv)
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert "Traceback" not in text, text
    assert status == 2, f"exit status {status}, output:\n{text}"
    errors = [line for line in captured.err.splitlines() if ERROR_LINE.search(line)]
    assert len(errors) == 1, f"want one error line, got:\n{captured.err}"
    assert case.names in errors[0], f"{case.names!r} not named in: {errors[0]}"
    assert result_files(tmp_path / case.out) == [], "a failed run left a result behind"
    return errors[0]


def cases(table: list[BadInput]):
    """``pytest.mark.parametrize`` over a table, with readable ids."""
    return pytest.mark.parametrize("case", table, ids=[c.id for c in table])
