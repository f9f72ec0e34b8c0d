"""Arena study throughput with bodies that touch, against the same loop without contacts.

    .venv/bin/python benchmarks/arena_throughput.py [--runs 20] [--controller practical]

Runs the arena family's first ``--runs`` layouts of cell 3 v 2 (seed 0) in one process,
twice: as the study runs them (robots are discs, contacts resolved every sub-step), and
with the contact resolution replaced by the walls alone (what the loop did before robots
had bodies).  Prints runs/s of each and the ratio; the compiled controller is built
once, before either is timed.
"""

from __future__ import annotations

import argparse
import time

from herding_ros.sim import arena
from herding_ros.sim.simulation import simulate
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed
from herding_ros.study.tasks import COMPILED


def _runs(scenarios) -> float:
    """runs/s of the scenarios in the core loop (controllers reused per size)."""
    start = time.perf_counter()
    for sc in scenarios:
        simulate(sc, sc.policy(COMPILED.controller(sc)))
    return len(scenarios) / (time.perf_counter() - start)


def _walls_only(self, dogs, sheep) -> None:
    """RobotBodies.resolve without the discs: every agent only kept inside the walls."""
    arena._clamp(dogs[:, :2], self.bounds, 0.0)
    arena._clamp(sheep[:, :2], self.bounds, 0.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--runs', type=int, default=20)
    p.add_argument('--controller', default='practical')
    args = p.parse_args()
    config = load_config(family='arena')
    scenarios = [
        random_scenario('arena', 3, 2, run_seed(0, 3, 2, r), config, controller=args.controller)
        for r in range(args.runs)
    ]
    _runs(scenarios[:1])  # compile before timing
    with_bodies = _runs(scenarios)
    resolve = arena.RobotBodies.resolve
    arena.RobotBodies.resolve = _walls_only
    try:
        without = _runs(scenarios)
    finally:
        arena.RobotBodies.resolve = resolve
    print(
        f'{args.runs} arena runs (3 v 2, {args.controller}): with contacts '
        f'{with_bodies:.2f} runs/s, without {without:.2f} runs/s, '
        f'ratio {with_bodies / without:.2f}'
    )


if __name__ == '__main__':
    main()
