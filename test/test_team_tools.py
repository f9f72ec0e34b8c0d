"""tools/team_effort.py: the paired effort of a team kind against the centralized kind."""

import csv
import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[1] / 'tools' / 'team_effort.py'
FIELDS = ['scenario', 'controller', 'collision', 'n_sheep', 'n_dogs', 'run', 'dog_effort']


def _study(tmp_path, rows):
    with open(tmp_path / 'results.csv', 'w', newline='') as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        for controller, run, effort in rows:
            writer.writerow(dict(zip(FIELDS, ['tables', controller, 'False', 2, 2, run, effort])))
    return tmp_path


def _run(*args):
    return subprocess.run(
        [sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True
    )


def test_pairs_on_the_seed_and_leaves_out_runaways(tmp_path):
    study = _study(
        tmp_path,
        [('paper', 0, 1.0), ('distributed', 0, 2.0), ('paper', 1, 2.0), ('distributed', 1, 3.0)]
        + [('paper', 2, 5e6), ('distributed', 2, 1.0)],  # the paper QP ran away: left out
    )
    out = _run(study)
    assert out.returncode == 0, out.stderr
    assert 'median 1.750 over 2 pairs' in out.stdout  # ratios 2.0 and 1.5
    assert 'paper 2.00 m, distributed 2.00 m' in out.stdout  # medians of all three runs


def test_a_missing_study_is_one_line_and_exit_2(tmp_path):
    out = _run(tmp_path / 'nowhere')
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
