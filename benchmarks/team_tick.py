"""One dog's share of a distributed tick beside the centralized paper QP's tick.

    .venv/bin/python benchmarks/team_tick.py [--sizes 5x3,50x10] [--states 20] [--rounds 20]

On the same seeded herding states, in the same process: the centralized tick (rows + QP,
``HerdingController.solve``) and what one dog of the ``distributed`` kind computes per tick:
the rows (every dog evaluates them: it sees every pose), their split, and ``--rounds`` ADMM
rounds of its own (one local QP and one sharing step each).  Prints medians and the ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from herding_ros.control.registry import ControlSpec, build_controller, make_policy
from herding_ros.core.team_qp import SharingADMM, split_rows


def states(n: int, m: int, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        r, a = rng.uniform(0.6, 2.0, n), rng.uniform(-np.pi, np.pi, n)
        sheep = np.c_[r * np.cos(a), r * np.sin(a)]
        yield sheep, sheep.mean(axis=0) + rng.uniform(-1.0, 1.0, (m, 2))


def measure(n: int, m: int, count: int, rounds: int) -> dict:
    spec = ControlSpec(controller='paper', p1=3.0, p2=3.0, dog_separation=None)
    ctrl = build_controller(spec, n, m)
    central, rows_t, own_t = [], [], []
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
        copy = SharingADMM(0, m, len(rows.b))
        proposals = np.zeros((m, 2))
        t0 = time.perf_counter()
        for _ in range(rounds):
            u = copy.propose(rows)
            proposals[0] = 0.0 if u is None else u
            copy.agree(rows, proposals)
        own_t.append(time.perf_counter() - t0)
    return {
        k: 1e3 * np.median(v) for k, v in (('central', central), ('rows', rows_t), ('own', own_t))
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--sizes', default='5x3,50x10')
    p.add_argument('--states', type=int, default=20)
    p.add_argument('--rounds', type=int, default=20)
    args = p.parse_args()
    print(
        '| size | centralized tick ms | one dog: rows + split ms | one dog: its rounds ms '
        '| one dog / centralized | its rounds / centralized |'
    )
    print('|---|---|---|---|---|---|')
    for size in args.sizes.split(','):
        n, m = (int(v) for v in size.split('x'))
        t = measure(n, m, args.states, args.rounds)
        dog = t['rows'] + t['own']
        print(
            f'| {n} x {m} | {t["central"]:.2f} | {t["rows"]:.2f} | {t["own"]:.2f} '
            f'| {dog / t["central"]:.2f} | {t["own"] / t["central"]:.2f} |'
        )


if __name__ == '__main__':
    main()
