"""One dog's share of a distributed tick beside the centralized paper QP's tick.

    .venv/bin/python benchmarks/team_tick.py [--sizes 5x3,50x10] [--states 20] [--rounds 20]

On the same seeded herding states, in the same process: the centralized tick (rows + QP,
``HerdingController.solve``) and what one dog of the ``distributed`` kind computes per tick
in its own process: the rows (every dog evaluates them: it sees every pose), their split,
and ``--rounds`` ADMM rounds of its own (one local QP and one sharing step each), both
round by round in numpy (the baseline) and as its process runs them (compiled, a round in
numpy where the compiled local QP proves no answer: ``own_rounds``).  Prints medians and
the ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from herding_ros.control.registry import ControlSpec, build_controller, make_policy
from herding_ros.core.team_qp import SharingADMM, split_rows
from herding_ros.core.team_rounds import own_rounds


def numpy_rounds(copy: SharingADMM, rows, proposals, rounds: int, start: int = 0) -> None:
    """Rounds ``start`` .. ``rounds`` of dog 0 round by round, its teammates held."""
    for _ in range(start, rounds):
        u = copy.propose(rows)
        proposals[0] = 0.0 if u is None else u
        copy.agree(rows, proposals)


def process_rounds(copy: SharingADMM, rows, proposals, rounds: int) -> None:
    """Dog 0's rounds as its process runs them (``DistributedPolicy._rounds``)."""
    done, compiled = 0, True
    while done < rounds:
        if compiled:
            n = own_rounds(copy, rows, rounds - done, proposals)[0]
            done, compiled = done + n, n > 0
            proposals[0] = copy.proposals[0]
        if done < rounds:
            numpy_rounds(copy, rows, proposals, done + 1, done)
            done += 1


def states(n: int, m: int, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        r, a = rng.uniform(0.6, 2.0, n), rng.uniform(-np.pi, np.pi, n)
        sheep = np.c_[r * np.cos(a), r * np.sin(a)]
        yield sheep, sheep.mean(axis=0) + rng.uniform(-1.0, 1.0, (m, 2))


def measure(n: int, m: int, count: int, rounds: int) -> dict:
    spec = ControlSpec(controller='paper', p1=3.0, p2=3.0, dog_separation=None)
    ctrl = build_controller(spec, n, m)
    central, rows_t, own_t, compiled_t = [], [], [], []
    for sheep, dogs in states(n, m, count):
        policy = make_policy(spec, sheep, dogs, ctrl)
        policy(sheep, dogs)  # warm: the same start for both
        t0 = time.perf_counter()
        policy(sheep, dogs)
        central.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        tick, A, b = ctrl.qp_rows(sheep, dogs)
        rows = split_rows(A, b, np.zeros(len(b)), m)
        rows_t.append(time.perf_counter() - t0)
        for way, times in ((numpy_rounds, own_t), (process_rounds, compiled_t)):
            way(SharingADMM(0, m, len(rows.b)), rows, np.zeros((m, 2)), rounds)  # compiled
            t0 = time.perf_counter()
            way(SharingADMM(0, m, len(rows.b)), rows, np.zeros((m, 2)), rounds)
            times.append(time.perf_counter() - t0)
    named = ('central', central), ('rows', rows_t), ('own', own_t), ('compiled', compiled_t)
    return {k: 1e3 * np.median(v) for k, v in named}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--sizes', default='5x3,50x10')
    p.add_argument('--states', type=int, default=20)
    p.add_argument('--rounds', type=int, default=20)
    args = p.parse_args()
    print(
        '| size | centralized tick ms | one dog: rows + split ms | its rounds, numpy ms '
        '| its rounds, compiled ms | one dog / centralized | its rounds / centralized |'
    )
    print('|---|---|---|---|---|---|---|')
    for size in args.sizes.split(','):
        n, m = (int(v) for v in size.split('x'))
        t = measure(n, m, args.states, args.rounds)
        dog = t['rows'] + t['compiled']
        print(
            f'| {n} x {m} | {t["central"]:.2f} | {t["rows"]:.2f} | {t["own"]:.2f} '
            f'| {t["compiled"]:.2f} | {dog / t["central"]:.2f} '
            f'| {t["compiled"] / t["central"]:.2f} |'
        )


if __name__ == '__main__':
    main()
