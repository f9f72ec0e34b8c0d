"""The command lines' argument parser: a bad argument is one line on stderr, exit 2.

argparse prints its whole usage block before the error; an operator scanning a log
or a script checking stderr wants the one line that names the bad value.  ``--help``
still prints the usage.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose ``error`` prints ``prog: error: message`` only."""

    def error(self, message: str):
        self.exit(2, f'{self.prog}: error: {message}\n')


def exit_code(run: Callable[[list[str] | None], int], argv: list[str] | None) -> int:
    """``run(argv)``'s return value, or the code a bad argument exits with (for a
    ``main`` that returns its code to a caller rather than leaving the process)."""
    try:
        return run(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def require_writable(parser: argparse.ArgumentParser, flag: str, folder: Path) -> None:
    """Make ``folder`` and prove it writable now (exit 2 naming it), before any work whose
    outcome would otherwise be lost when it is written at the end."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / '.write_test'
        probe.write_text('ok')
        probe.unlink()
    except OSError as exc:
        parser.error(f'{flag} {folder}: not writable ({exc.strerror or exc})')
