"""results.csv: its columns, reading it back, and the summary.

Runs are recorded in the study's database (store.py), which exports results.csv
in task order.  Reading and summarising stream row by row: memory grows with the
number of cells, not of runs.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable, Iterator

COLUMNS = [
    'scenario',
    'controller',
    'model',
    'n_sheep',
    'n_dogs',
    'collision',
    'run',
    'seed',
    'success',
    'collided',
    'breach_time',
    'recovered_at',
    'closest_zone_margin',
    'closest_dog_sheep',
    'qp_failures',
    'max_dog_speed',
    'dog_distance',
    'dog_effort',
    'max_slack',
    'p1',
    'p2',
    'head_start',
    'closest_dog_dog',
    'closest_sheep_sheep',
    'closest_wall',
    'contacts_dog_dog',
    'contacts_dog_sheep',
    'contacts_sheep_sheep',
    'contacts_dog_wall',
    'contacts_sheep_wall',
    'error',
]
#: The contact counters a summary counts runs of (the robots' bodies, sim/contact.py).
CONTACT_RUNS = (
    'contacts_dog_dog',
    'contacts_dog_sheep',
    'contacts_sheep_sheep',
    'contacts_dog_wall',
    'contacts_sheep_wall',
)
#: Breaches shallower than this (1 mm) are counted separately as grazes in summary.json:
#: still failures, but they show where h -> 0 meets the sampling period.
GRAZE = 1e-3
#: The paper's Table I (no collision rows) and Table II (with), [n_sheep][n_dogs].
PAPER_GRID = (2, 4, 6, 8, 10)
PAPER_TABLES = {
    False: {
        2: [100, 100, 100, 100, 100],
        4: [100, 100, 100, 100, 100],
        6: [100, 98, 100, 100, 100],
        8: [100, 98, 100, 100, 98],
        10: [100, 98, 98, 100, 96],
    },
    True: {
        2: [72, 99, 99, 100, 100],
        4: [62, 74, 90, 97, 100],
        6: [28, 83, 99, 99, 100],
        8: [63, 82, 100, 100, 100],
        10: [70, 79, 90, 91, 94],
    },
}
_INT = (
    'n_sheep',
    'n_dogs',
    'run',
    'seed',
    'qp_failures',
    'index',
    'contacts_dog_dog',
    'contacts_dog_sheep',
    'contacts_sheep_sheep',
    'contacts_dog_wall',
    'contacts_sheep_wall',
)
_BOOL = ('success', 'collided', 'collision')
_TEXT = ('scenario', 'controller', 'model', 'error')


def _value(key: str, text: str):
    if text == '':
        return None
    if key in _BOOL:
        if text not in ('True', 'False'):
            raise ValueError(f'{key} must be True or False, got {text!r}')
        return text == 'True'
    if key in _TEXT:
        return text
    if key in _INT:
        return int(text)
    return float(text)


def parse_row(texts: dict) -> dict:
    """A CSV row's strings with their types restored; ValueError naming a bad field."""
    return {k: _value(k, v) for k, v in texts.items()}


def iter_rows(path: Path) -> Iterator[dict]:
    """Rows of a results.csv with their types restored, one at a time."""
    with open(path, newline='') as fh:
        for row in csv.DictReader(fh):
            yield parse_row(row)


def read_rows(path: Path) -> list[dict]:
    """All rows of a results.csv with their types restored."""
    return list(iter_rows(path))


def paper_value(collision: bool, n_sheep: int, n_dogs: int) -> int | None:
    """The paper's success rate for a cell, or None outside its grid."""
    row = PAPER_TABLES[collision].get(n_sheep)
    if row is None or n_dogs not in PAPER_GRID:
        return None
    return row[PAPER_GRID.index(n_dogs)]


def variant(cell: dict) -> str:
    """A cell's column name in the tables: the controller, with its model unless 'known'."""
    model = cell.get('model') or 'known'
    return cell['controller'] if model == 'known' else f'{cell["controller"]}-{model}'


def _empty_cell() -> dict:
    """A cell's counters before its first run."""
    return {
        'runs': 0,
        'success': 0,
        'collided': 0,
        'qp_failure_runs': 0,
        **{k: 0 for k in CONTACT_RUNS},
        'distance_sum': 0.0,
        'distance_runs': 0,
        'effort_sum': 0.0,
        'effort_runs': 0,
        'graze': 0,
        'ahead': 0,
        'ahead_success': 0,
        'behind': 0,
        'behind_success': 0,
    }


def _count(c: dict, r: dict) -> None:
    """Add one results.csv row to its cell's counters."""
    c['runs'] += 1
    c['success'] += bool(r['success'])
    if r.get('head_start') is not None:  # older results.csv files lack the column
        side = 'ahead' if float(r['head_start']) >= 0 else 'behind'
        c[side] += 1
        c[f'{side}_success'] += bool(r['success'])
    margin = r.get('closest_zone_margin')
    c['graze'] += (
        not r['success'] and not r.get('error') and margin is not None and float(margin) > -GRAZE
    )
    c['collided'] += bool(r['collided'])
    for k in CONTACT_RUNS:  # runs with at least one contact of the class
        c[k] += bool(r.get(k))
    c['qp_failure_runs'] += bool(r.get('qp_failures'))
    if r.get('dog_distance') is not None:
        c['distance_sum'] += float(r['dog_distance'])
        c['distance_runs'] += 1
    if r.get('dog_effort') not in (None, ''):  # older results.csv files lack the column
        c['effort_sum'] += float(r['dog_effort'])
        c['effort_runs'] += 1


def summarise(rows: Iterable[dict]) -> dict:
    """Success and collision rates per (controller, model, collision, n, m) cell, streaming."""
    cells: dict = {}
    for r in rows:
        key = (
            r['controller'],
            r.get('model') or 'known',
            bool(r['collision']),
            int(r['n_sheep']),
            int(r['n_dogs']),
        )
        _count(cells.setdefault(key, _empty_cell()), r)
    out = []
    for (ctrl, model, col, n, m), c in sorted(cells.items()):
        out.append(
            {
                'controller': ctrl,
                'model': model,
                'collision': col,
                'n_sheep': n,
                'n_dogs': m,
                'runs': c['runs'],
                'success_rate': 100.0 * c['success'] / c['runs'],
                'collision_rate': 100.0 * c['collided'] / c['runs'],
                'qp_failure_runs': c['qp_failure_runs'],
                **{f'{k}_runs': c[k] for k in CONTACT_RUNS},
                'graze_rate': 100.0 * c['graze'] / c['runs'],
                'mean_dog_distance': c['distance_sum'] / c['distance_runs']
                if c['distance_runs']
                else None,
                'mean_dog_effort': c['effort_sum'] / c['effort_runs'] if c['effort_runs'] else None,
                'paper_success_rate': paper_value(col, n, m),
                # Runs where some dog can (ahead) or no dog can (behind) reach the flock's
                # entry point first, and how many of each the controller won (head_start.py).
                **{k: c[k] for k in ('ahead', 'ahead_success', 'behind', 'behind_success')},
            }
        )
    return {'cells': out}
