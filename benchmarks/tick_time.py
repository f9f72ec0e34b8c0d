"""Time one control tick (rows + QP) on replayed closed-loop states, against a naive baseline.

    python benchmarks/tick_time.py [--sizes 2x2,10x10,50x10,100x20] [--ticks 400]

The states come from a closed-loop run on the Monte Carlo adversarial layout
(collision rows on, one zone), so active and inactive ticks occur as they do in
use; the paper's QP is then timed on every state.  Up to 10 x 10 the paper's
controller drives the run; for larger flocks it loses the flock within seconds
and every later tick is infeasible, so there the practical controller (2 m/s)
drives the run and the paper's QP is timed on its states.  Baseline, in the same process on the same states: a plain
CasADi Function call with numpy conversion plus a fresh ProxSuite QP every tick.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from herding_ros.control.registry import ControlSpec
from herding_ros.core.portable import proxsuite
from herding_ros.sim.simulation import SheepIntegrator, simulate
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed


def states(n: int, m: int, ticks: int):
    cfg = load_config()
    cfg['duration'] = ticks / cfg.get('control_rate', ControlSpec().control_rate)
    extra = max(0.0, 0.12 * n**0.5 - cfg['flock_radius'])  # room for large flocks,
    cfg['flock_radius'] += extra  # kept outside the zone
    cfg['flock_distance'] = [d + extra for d in cfg['flock_distance']]
    sc = random_scenario('adversarial', n, m, run_seed(0, n, m, 0), cfg, collision=True)
    t0 = time.perf_counter()
    ctrl = sc.build_controller()
    build = time.perf_counter() - t0
    driver = sc if n * (n + m) <= 200 else sc.with_(controller='practical', dog_max_speed=2.0)
    traj = simulate(driver, driver.policy(), SheepIntegrator(sc.model, n, m))
    sc.policy(ctrl)  # p1, p2 from the initial state, as in use
    return sc, ctrl, build, traj


def time_ours(ctrl, traj) -> np.ndarray:
    ctrl.reset()
    out = []
    for xs, xd in zip(traj.sheep[:-1], traj.dogs[:-1]):
        t0 = time.perf_counter()
        ctrl.solve(xs, xd)
        out.append(time.perf_counter() - t0)
    return np.array(out)


def time_naive(sc, ctrl, traj) -> np.ndarray:
    from herding_ros.core.controller import HerdingController

    vm = HerdingController.of(
        sc.model,
        len(sc.sheep),
        len(sc.dogs),
        zones=sc.zone_objects,
        collision=True,
        p1=ctrl.p1,
        p2=ctrl.p2,
        gamma=ctrl.gamma,
        compile=False,
        builder='graph',
    )
    fn, p = vm.buffers.builder._tick.function, vm.buffers.p.copy()
    k = 2 * len(sc.dogs)
    out = []
    for xs, xd in zip(traj.sheep[:-1], traj.dogs[:-1]):
        t0 = time.perf_counter()
        at, b = fn(xs.ravel(), xd.ravel(), p)[:2]
        A, b = np.array(at).T, np.array(b).ravel()
        qp = proxsuite.proxqp.dense.QP(k, 0, len(b))
        qp.init(2 * np.eye(k), np.zeros(k), None, None, A, np.full(len(b), -1e20), b)
        qp.solve()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def fmt(t: np.ndarray) -> str:
    us = t * 1e6
    return f'median {np.median(us):8.1f} us  p99 {np.percentile(us, 99):9.1f} us  max {us.max():9.1f} us'


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--sizes', default='2x2,10x10,50x10,100x20')
    ap.add_argument('--ticks', type=int, default=400)
    args = ap.parse_args()
    for size in args.sizes.split(','):
        n, m = map(int, size.split('x'))
        sc, ctrl, build, traj = states(n, m, args.ticks)
        ours = time_ours(ctrl, traj)
        solver = sum(1 for xs, xd in zip(traj.sheep[:-1], traj.dogs[:-1]) if ctrl.solve(xs, xd).ok)
        print(
            f'{n:3d} sheep x {m:2d} dogs ({ctrl.n_rows} rows, builder={ctrl.buffers.kind}, '
            f'compiled={ctrl.compiled}, build {build:.1f} s, {len(ours)} ticks, '
            f'{solver} solved by the paper QP, driver success={traj.metrics["success"]})'
        )
        print(f'    ours : {fmt(ours)}', flush=True)
        naive = time_naive(sc, ctrl, traj)
        print(f'    naive: {fmt(naive)}')
        print(
            f'    speed-up (median) {np.median(naive) / np.median(ours):6.1f}x, '
            f'(p99) {np.percentile(naive, 99) / np.percentile(ours, 99):6.1f}x',
            flush=True,
        )


if __name__ == '__main__':
    main()
