"""Every pair of runs on the same seed that a team kind and the centralized kind split.

    .venv/bin/python tools/team_losses.py STUDY_DIR [--kind distributed] [--baseline paper]

One line per pair that one kind won and the other lost (table, cell, run, the winner, both
closest zone margins and both fastest dog speeds), then a count: so that a loss by a
floating-point tie on the boundary (both hold h = 0, margins of 1e-15 to 1e-7 m) is told
from a real breach, and a run the baseline lost because its unbounded QP sent a dog off
faster than RUNAWAY_SPEED is told from one it lost while driving sensibly.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from herding_ros.study.results import read_rows

#: A dog commanded faster than this [m/s] ran away: the paper's point dogs have no speed
#: cap, and in the paper's layouts the dogs that hold drive at most a few tens of m/s.
RUNAWAY_SPEED = 100.0


def _number(value, form: str) -> str:
    return '-' if value is None else format(value, form)


def _line(key, winner: str, kind: dict, base: dict) -> str:
    collision, n, m, run = key
    margins = [_number(r['closest_zone_margin'], '+.2e') for r in (kind, base)]
    speeds = [_number(r['max_dog_speed'], '.3g') for r in (kind, base)]
    return f'| {collision} | {n} x {m} | {run} | {winner} | {" | ".join(margins + speeds)} |'


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('study', type=Path)
    p.add_argument('--kind', default='distributed')
    p.add_argument('--baseline', default='paper')
    args = p.parse_args(argv)
    try:
        rows = read_rows(args.study / 'results.csv')
    except (OSError, ValueError) as exc:
        print(f'team_losses: cannot read {args.study / "results.csv"}: {exc}', file=sys.stderr)
        return 2
    runs: dict = {args.kind: {}, args.baseline: {}}
    for r in rows:
        if r['controller'] in runs:
            runs[r['controller']][r['collision'], r['n_sheep'], r['n_dogs'], r['run']] = r
    kind, base = runs[args.kind], runs[args.baseline]
    split = [
        key for key in sorted(kind) if key in base and kind[key]['success'] != base[key]['success']
    ]
    if not any(key in base for key in kind):
        print(f'team_losses: no run of both {args.kind} and {args.baseline}', file=sys.stderr)
        return 2
    k, b = args.kind, args.baseline
    print(
        f'| collision rows | sheep x dogs | run | won by | {k} margin m | {b} margin m'
        f' | {k} fastest dog m/s | {b} fastest dog m/s |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for key in split:
        winner = args.kind if kind[key]['success'] else args.baseline
        print(_line(key, winner, kind[key], base[key]))
    won = [key for key in split if kind[key]['success']]
    ran_away = [key for key in won if _ran_away(base[key])]
    print(
        f'{len(split)} pairs split: {args.kind} won {len(won)} ({len(ran_away)} where the'
        f' {args.baseline} dogs drove faster than {RUNAWAY_SPEED:g} m/s), {args.baseline}'
        f' won {len(split) - len(won)}; {args.kind} lost'
        f' {sum(not r["success"] for r in kind.values())} runs in all'
    )
    tame = [key for key in kind if key in base and not _ran_away(kind[key], base[key])]
    gain = sum(kind[key]['success'] - base[key]['success'] for key in tame)
    print(
        f'pairs where no dog of either drove faster than {RUNAWAY_SPEED:g} m/s: {len(tame)},'
        f' {args.kind} minus {args.baseline} {100.0 * gain / max(len(tame), 1):+.2f} points'
    )
    return 0


def _ran_away(*runs: dict) -> bool:
    """Whether a dog of any of these runs drove faster than RUNAWAY_SPEED."""
    return any((r['max_dog_speed'] or 0.0) > RUNAWAY_SPEED for r in runs)


if __name__ == '__main__':
    raise SystemExit(main())
