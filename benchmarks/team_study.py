"""A study's runs per second with a team kind against its centralized kind, same process.

    .venv/bin/python benchmarks/team_study.py [--scenario adversarial] [--sheep 4 --dogs 4]
        [--runs 5] [--kinds paper,distributed] [--set KEY=VALUE ...]

Runs the same tasks of one study cell (the study's own ``run_task``, the same seeds) for
each kind in turn, after one warm-up task each (the compiled rows are built once per size),
and prints each kind's runs per second and its ratio to the first kind's.
"""

from __future__ import annotations

import argparse
import time

from herding_ros.study.config import load_config
from herding_ros.study.families import run_seed
from herding_ros.study.tasks import Task, run_task


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--scenario', default='adversarial')
    p.add_argument('--sheep', type=int, default=4)
    p.add_argument('--dogs', type=int, default=4)
    p.add_argument('--runs', type=int, default=5)
    p.add_argument('--kinds', default='paper,distributed')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = p.parse_args()
    config = load_config(sets=args.set, family=args.scenario)
    kinds = args.kinds.split(',')
    rates = {}
    for kind in kinds:
        tasks = [
            Task(
                args.scenario,
                kind,
                args.sheep,
                args.dogs,
                True,
                r,
                run_seed(0, args.sheep, args.dogs, r),
            )
            for r in range(args.runs + 1)
        ]
        run_task(tasks[0], config)  # warm-up: compiled rows, caches
        start = time.perf_counter()
        for task in tasks[1:]:
            run_task(task, config)
        rates[kind] = args.runs / (time.perf_counter() - start)
    base = rates[kinds[0]]
    print(f'| kind | runs/s | {kinds[0]} runs/s / kind runs/s |')
    print('|---|---|---|')
    for kind, rate in rates.items():
        print(f'| {kind} | {rate:.3f} | {base / rate:.2f} |')


if __name__ == '__main__':
    main()
