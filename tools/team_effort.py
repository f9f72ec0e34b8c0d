"""The dogs' effort of a team kind against the centralized kind, paired on the same seeds.

    .venv/bin/python tools/team_effort.py STUDY_DIR [--kind distributed] [--baseline paper]

Effort is results.csv's ``dog_effort`` (the dogs' total sum of |u| dt, m).  Prints the median
of the paired ratio (kind / baseline) over the runs where neither ran away (effort below
RUNAWAY m: the paper's unbounded QP can send dogs off at absurd speeds), and each table's
median effort per run for both kinds.
"""

from __future__ import annotations

import math
import statistics

from team_pairs import paired_runs

#: A run whose dogs drove farther than this [m] ran away (a bounded arena is a few metres).
RUNAWAY = 1000.0


def main(argv=None) -> int:
    read = paired_runs('team_effort', __doc__.split('\n')[0], argv)
    if read == 2:
        return 2
    args, _, pairs = read
    effort = {
        key: {
            c: math.nan if r['dog_effort'] is None else r['dog_effort']
            for c, r in zip((args.kind, args.baseline), both)
        }
        for key, both in pairs.items()
    }
    tame = [v for v in effort.values() if all(math.isfinite(e) and e < RUNAWAY for e in v.values())]
    ratios = [v[args.kind] / v[args.baseline] for v in tame if v[args.baseline] > 0]
    print(
        f'paired effort ratio {args.kind} / {args.baseline}: median {statistics.median(ratios):.3f}'
        f' over {len(ratios)} pairs (runs where neither ran away)'
    )
    for table in sorted({k[1] for k in effort}):
        cell = [v for k, v in effort.items() if k[1] == table]
        medians = [statistics.median(v[c] for v in cell) for c in (args.baseline, args.kind)]
        print(
            f'collision rows {table}: median effort per run {args.baseline} {medians[0]:.2f} m,'
            f' {args.kind} {medians[1]:.2f} m'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
