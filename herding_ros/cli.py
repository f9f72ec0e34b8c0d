"""The command lines' argument parser: a bad argument is one line on stderr, exit 2.

argparse prints its whole usage block before the error; an operator scanning a log
or a script checking stderr wants the one line that names the bad value.  ``--help``
still prints the usage.
"""

from __future__ import annotations

import argparse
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
