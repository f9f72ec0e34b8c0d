"""The dogs' effort of a team kind against the centralized kind, paired on the same seeds.

    .venv/bin/python tools/team_effort.py STUDY_DIR [--kind distributed] [--baseline paper]

Effort is results.csv's ``dog_effort`` (the dogs' total sum of |u| dt, m).  Prints the median
of the paired ratio (kind / baseline) over the runs where neither ran away (effort below
RUNAWAY m: the paper's unbounded QP can send dogs off at absurd speeds), and each table's
median effort per run for both kinds.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path

from herding_ros.study.results import read_rows

#: A run whose dogs drove farther than this [m] ran away (a bounded arena is a few metres).
RUNAWAY = 1000.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('study', type=Path)
    p.add_argument('--kind', default='distributed')
    p.add_argument('--baseline', default='paper')
    args = p.parse_args(argv)
    try:
        rows = read_rows(args.study / 'results.csv')
    except (OSError, ValueError) as exc:
        print(f'team_effort: cannot read {args.study / "results.csv"}: {exc}', file=sys.stderr)
        return 2
    pairs: dict = defaultdict(dict)
    for row in rows:
        key = (row['scenario'], row['collision'], row['n_sheep'], row['n_dogs'], row['run'])
        effort = row['dog_effort']
        pairs[key][row['controller']] = math.nan if effort is None else effort
    both = [v for v in pairs.values() if args.kind in v and args.baseline in v]
    if not both:
        print(f'team_effort: no run of both {args.kind} and {args.baseline}', file=sys.stderr)
        return 2
    tame = [v for v in both if all(math.isfinite(e) and e < RUNAWAY for e in v.values())]
    ratios = [v[args.kind] / v[args.baseline] for v in tame if v[args.baseline] > 0]
    print(
        f'paired effort ratio {args.kind} / {args.baseline}: median {statistics.median(ratios):.3f}'
        f' over {len(ratios)} pairs (runs where neither ran away)'
    )
    tables = sorted({k[1] for k, v in pairs.items() if v in both})
    for table in tables:
        cell = [v for k, v in pairs.items() if k[1] == table and v in both]
        medians = [statistics.median(v[c] for v in cell) for c in (args.baseline, args.kind)]
        print(
            f'collision rows {table}: median effort per run {args.baseline} {medians[0]:.2f} m,'
            f' {args.kind} {medians[1]:.2f} m'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
