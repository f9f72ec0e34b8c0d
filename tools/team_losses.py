"""Every run a team kind lost in a study, beside the centralized kind's run on the same seed.

    .venv/bin/python tools/team_losses.py STUDY_DIR [--kind distributed] [--baseline paper]

Prints one line per lost run (table, cell, run, the closest zone margin of both), so that a
loss by a floating-point tie on the boundary (both hold h = 0) is told from a real breach.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def _margin(row: dict) -> str:
    value = row.get('closest_zone_margin') or ''
    return f'{float(value):+.2e}' if value else '-'


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('study', type=Path)
    p.add_argument('--kind', default='distributed')
    p.add_argument('--baseline', default='paper')
    args = p.parse_args(argv)
    try:
        with open(args.study / 'results.csv', newline='') as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        p.error(f'{args.study}: no readable results.csv ({exc.strerror or exc})')

    def key(r):
        return r['collision'], int(r['n_sheep']), int(r['n_dogs']), int(r['run'])

    base = {key(r): r for r in rows if r['controller'] == args.baseline}
    print(
        f'| collision rows | sheep x dogs | run | {args.kind} margin m | {args.baseline} margin m |'
    )
    print('|---|---|---|---|---|')
    lost = [r for r in rows if r['controller'] == args.kind and r['success'] != 'True']
    for r in sorted(lost, key=key):
        b = base.get(key(r))
        col, n, m, run = key(r)
        print(f'| {col} | {n} x {m} | {run} | {_margin(r)} | {_margin(b) if b else "-"} |')
    print(f'{len(lost)} runs lost by {args.kind}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
