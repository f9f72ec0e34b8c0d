"""Time one tick of the predictive controller beside the practical controller.

    python benchmarks/predictive_tick.py [--sizes 2x2,4x4,10x10] [--runs 3] [--duration 3]
                                         [--scenario transit|arena] [--set KEY=VALUE ...]

Closed-loop runs of the speed-limited transit family, or of the table (``--scenario
arena``: robots, motion capture, walls, its 5 s horizon; the practical policy is then
timed without the robots' bodies, which only the arena loop gives it).  The predictive
controller drives them, so its plans meet the states they create; every tick is timed for
the predictive policy (plan + CBF-QP) and, on the same states in the same process,
for the practical policy.  Prints median / p99 / max in milliseconds, the ratio of
the medians, and how the plans ended (planned / plan_timeout / plan_failed).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed


def _timed(policy):
    times, statuses = [], Counter()

    def call(xs, xd):
        t0 = time.perf_counter()
        out = policy(xs, xd)
        times.append(time.perf_counter() - t0)
        statuses[out.plan_status or out.status] += 1
        return out

    call.controller = getattr(policy, 'controller', None)
    return call, times, statuses


def measure(
    n: int, m: int, runs: int, duration: float, family: str = 'transit', sets: tuple = ()
) -> dict:
    from herding_ros.sim.simulation import simulate

    paths = None if family == 'arena' else ['experiments/speed_limited.yaml']
    cfg = load_config(paths, [*sets, f'duration={duration}'], family)
    pred_t, prac_t, status = [], [], Counter()
    for r in range(runs):
        sc = random_scenario(family, n, m, run_seed(0, n, m, r), cfg, controller='predictive')
        policy, times, statuses = _timed(sc.policy())
        states = []

        def record(xs, xd, policy=policy, states=states):
            states.append((xs.copy(), xd.copy()))
            return policy(xs, xd)

        record.controller = policy.controller
        simulate(sc, record)
        pred_t += times[1:]  # the first tick builds the QP
        status.update(statuses)
        practical = sc.with_(controller='practical').policy()
        for xs, xd in states[1:]:
            t0 = time.perf_counter()
            practical(xs, xd)
            prac_t.append(time.perf_counter() - t0)
    return {
        'predictive': np.array(pred_t) * 1e3,
        'practical': np.array(prac_t) * 1e3,
        'status': status,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--sizes', default='2x2,4x4,10x10')
    p.add_argument('--runs', type=int, default=3)
    p.add_argument('--duration', type=float, default=3.0)
    p.add_argument('--scenario', default='transit', choices=('transit', 'arena'))
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = p.parse_args()
    print('| size | controller | median ms | p99 ms | max ms | ticks |')
    print('|---|---|---|---|---|---|')
    for size in args.sizes.split(','):
        n, m = (int(v) for v in size.split('x'))
        res = measure(n, m, args.runs, args.duration, args.scenario, tuple(args.set))
        for name in ('predictive', 'practical'):
            t = res[name]
            print(
                f'| {n} x {m} | {name} | {np.median(t):.2f} | {np.percentile(t, 99):.2f} | '
                f'{t.max():.2f} | {len(t)} |'
            )
        ratio = np.median(res['predictive']) / np.median(res['practical'])
        print(f'| {n} x {m} | ratio of medians | {ratio:.1f} x | | | |')
        print(f'| {n} x {m} | plan status | {dict(res["status"])} | | | |')


if __name__ == '__main__':
    main()
