"""Every pair of runs on the same seed that a team kind and the centralized kind split.

    .venv/bin/python tools/team_losses.py STUDY_DIR [--kind distributed] [--baseline paper]

One line per pair that one kind won and the other lost (table, cell, run, the winner, both
closest zone margins and both fastest dog speeds), then a count: so that a loss by a
floating-point tie on the boundary (both hold h = 0, margins of 1e-15 to 1e-7 m) is told
from a real breach, and a run the baseline lost because its unbounded QP sent a dog off
faster than RUNAWAY_SPEED is told from one it lost while driving sensibly.
"""

from __future__ import annotations

from team_pairs import paired_runs

#: A dog commanded faster than this [m/s] ran away: the paper's point dogs have no speed
#: cap, and in the paper's layouts the dogs that hold drive at most a few tens of m/s.
RUNAWAY_SPEED = 100.0


def _number(value, form: str) -> str:
    return '-' if value is None else format(value, form)


def _line(key, winner: str, kind: dict, base: dict) -> str:
    _, collision, n, m, run = key
    margins = [_number(r['closest_zone_margin'], '+.2e') for r in (kind, base)]
    speeds = [_number(r['max_dog_speed'], '.3g') for r in (kind, base)]
    return f'| {collision} | {n} x {m} | {run} | {winner} | {" | ".join(margins + speeds)} |'


def main(argv=None) -> int:
    read = paired_runs('team_losses', __doc__.split('\n')[0], argv)
    if read == 2:
        return 2
    args, kind_runs, pairs = read
    split = {key: both for key, both in pairs.items() if both[0]['success'] != both[1]['success']}
    k, b = args.kind, args.baseline
    print(
        f'| collision rows | sheep x dogs | run | won by | {k} margin m | {b} margin m'
        f' | {k} fastest dog m/s | {b} fastest dog m/s |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for key, (kind, base) in split.items():
        print(_line(key, args.kind if kind['success'] else args.baseline, kind, base))
    won = [both for both in split.values() if both[0]['success']]
    ran_away = [both for both in won if _ran_away(both[1])]
    print(
        f'{len(split)} pairs split: {args.kind} won {len(won)} ({len(ran_away)} where the'
        f' {args.baseline} dogs drove faster than {RUNAWAY_SPEED:g} m/s), {args.baseline}'
        f' won {len(split) - len(won)}; {args.kind} lost'
        f' {sum(not r["success"] for r in kind_runs)} runs in all'
    )
    tame = [both for both in pairs.values() if not _ran_away(*both)]
    gain = sum(kind['success'] - base['success'] for kind, base in tame)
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
