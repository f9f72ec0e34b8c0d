"""tools/team_effort.py and tools/team_losses.py: a team kind against the centralized kind,
paired on the same seeds."""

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


LOSSES = Path(__file__).resolve().parents[1] / 'tools' / 'team_losses.py'
PAIR_FIELDS = ['controller', 'collision', 'n_sheep', 'n_dogs', 'run', 'success']
PAIR_FIELDS += ['closest_zone_margin', 'max_dog_speed']


def test_losses_lists_the_split_pairs_and_the_runaways(tmp_path):
    runs = [  # (controller, run, success, margin, fastest dog)
        ('paper', 0, True, 0.1, 2.0),
        ('distributed', 0, True, 0.1, 2.0),  # both won: not listed
        ('paper', 1, False, -0.2, 5e3),
        ('distributed', 1, True, 0.01, 20.0),  # the paper dogs ran away
        ('paper', 2, True, 1e-12, 3.0),
        ('distributed', 2, False, -1e-12, 3.0),  # a tie on the boundary
    ]
    with open(tmp_path / 'results.csv', 'w', newline='') as f:
        writer = csv.DictWriter(f, PAIR_FIELDS)
        writer.writeheader()
        for controller, run, success, margin, speed in runs:
            values = [controller, 'True', 4, 2, run, success, margin, speed]
            writer.writerow(dict(zip(PAIR_FIELDS, values)))
    out = subprocess.run(
        [sys.executable, str(LOSSES), str(tmp_path)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert '| True | 4 x 2 | 1 | distributed | +1.00e-02 | -2.00e-01 | 20 | 5e+03 |' in lines
    assert '| True | 4 x 2 | 2 | paper | -1.00e-12 | +1.00e-12 | 3 | 3 |' in lines
    assert not any('| 4 x 2 | 0 |' in line for line in lines)
    assert lines[-2].startswith('2 pairs split: distributed won 1 (1 where the paper dogs')
    assert lines[-2].endswith('paper won 1; distributed lost 1 runs in all')
    assert lines[-1].endswith(': 2, distributed minus paper -50.00 points')  # runs 0 and 2
    missing = subprocess.run(
        [sys.executable, str(LOSSES), str(tmp_path / 'nowhere')], capture_output=True, text=True
    )
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1
