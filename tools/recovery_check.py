"""Recovery over the core loop or over ROS: sheep start inside a zone, the dogs 1-2 m away.

    .venv/bin/python tools/recovery_check.py --runs 50                # the core loop
    .venv/bin/python tools/recovery_check.py --runs 50 --ros          # herding_sim's nodes

Layouts are the ``recovery`` study family's (config/montecarlo_recovery.yaml: robot sheep
and dogs at 0.3 m/s, 2 mm motion-capture noise, 20 Hz), run r of case NvM drawn from
seed (seed, N, M, r) exactly as herding_montecarlo draws it.  A run counts when every
sheep is out within recovery_limit, none enters again and no dog touches anything.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from herding_ros import simulate
from herding_ros.cli import OneLineParser
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed


def _case(text: str) -> tuple[int, int]:
    n, _, m = text.partition('v')
    if not (n.isdigit() and m.isdigit() and int(n) > 0 and int(m) > 0):
        raise ValueError(f'a case is NvM, e.g. 2v2, got {text!r}')
    return int(n), int(m)


def main(argv=None) -> int:
    p = OneLineParser(prog='recovery_check', description=__doc__.split('\n')[0])
    p.add_argument('--cases', default='1v1,2v2')
    p.add_argument('--runs', type=int, default=50)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--controller', default='practical')
    p.add_argument('--ros', action='store_true', help='run herding_sim (ROS topics) instead')
    args = p.parse_args(argv)
    try:
        cases = [_case(c) for c in args.cases.split(',')]
    except ValueError as exc:
        p.error(str(exc))
    if args.runs < 1:
        p.error(f'--runs must be >= 1, got {args.runs}')
    config = load_config(family='recovery')
    if args.ros:
        from herding_ros.nodes.herding_sim import isolate, run_arena

        isolate()
    print(
        f'| case | runs | out within the limit, then held | dog contacts | slowest out [s] |'
        f'  ({"ROS" if args.ros else "core loop"}, {args.controller}, seed {args.seed})'
    )
    print('|---|---|---|---|---|')
    for n, m in cases:
        good = contact = 0
        slowest = 0.0
        for r in range(args.runs):
            sc = random_scenario(
                'recovery', n, m, run_seed(args.seed, n, m, r), config, controller=args.controller
            )
            metrics = run_arena(sc).metrics if args.ros else simulate(sc, sc.policy()).metrics
            good += metrics['success'] and not metrics['collided']
            contact += metrics['collided']
            if metrics['recovered_at'] is not None:
                slowest = max(slowest, metrics['recovered_at'])
        print(
            f'| {n}v{m} | {args.runs} | {good} ({100.0 * good / args.runs:.0f} %) | '
            f'{contact} | {slowest:.2f} |',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
