"""Worst case of constraint generation: thousands of soft rows, many of them slack at the optimum.

    python benchmarks/soft_rows_worst_case.py [--rows 2100] [--whole-set]

Random unit-scale rows over 40 velocities (a 100 x 20 problem's size), every row soft
(the relaxed QP of the practical controller), a fraction violated at u = 0.  Prints
time and status of one solve with the bounded generation (MAX_WORKING_SET rows at
most).  ``--whole-set`` also times the earlier behaviour, one dense solve of every
row after MAX_ROUNDS rounds (minutes per solve at 2,100 rows), and the ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import herding_ros.core.qp as qp_module
from herding_ros.core.qp import BarrierQP


def solve_once(A, b, whole_set: bool) -> tuple[float, str]:
    saved = qp_module.MAX_WORKING_SET
    qp_module.MAX_WORKING_SET = 10**9 if whole_set else saved
    try:
        qp = BarrierQP(
            A.shape[1], np.ones(len(b), dtype=bool), slack_penalty=np.full(len(b), 1e5), u_max=1.8
        )
        t0 = time.perf_counter()
        out = qp.solve(A, b)
        return time.perf_counter() - t0, out.status
    finally:
        qp_module.MAX_WORKING_SET = saved


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--rows', type=int, default=2100)
    ap.add_argument('--whole-set', action='store_true')
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    for frac in (0.02, 0.1, 0.5):
        A = rng.normal(size=(args.rows, 40))
        b = np.where(
            rng.uniform(size=args.rows) < frac,
            -rng.uniform(0, 1, args.rows),
            rng.uniform(0.5, 3, args.rows),
        )
        t, status = solve_once(A, b, False)
        line = f'{frac:4.0%} violated: bounded {t * 1e3:9.1f} ms ({status})'
        if args.whole_set:
            t_old, status_old = solve_once(A, b, True)
            line += f'   whole set {t_old * 1e3:10.1f} ms ({status_old})   ratio {t_old / t:6.0f}x'
        print(line, flush=True)


if __name__ == '__main__':
    main()
