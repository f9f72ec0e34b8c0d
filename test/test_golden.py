"""Study rows unchanged: a small grid per family against test/golden/ (tools/golden_rows.py).

A refactor must leave every paper, parked and practical row bit-identical; a commit whose
bug fix changes rows regenerates the files (``tools/golden_rows.py --write``) and says so.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tools'))

import golden_rows


@pytest.mark.parametrize('family', golden_rows.FAMILIES)
def test_golden_rows_are_unchanged(family, capsys):
    path = golden_rows.GOLDEN / f'{family}.csv'
    now = golden_rows.rows(family)
    capsys.readouterr()
    assert now == path.read_bytes(), f'{family}: rows differ from {path}'
