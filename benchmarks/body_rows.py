"""Cost of the collision rows between robot bodies, against the compiled point rows.

    .venv/bin/python benchmarks/body_rows.py [--sizes 2x2,5x3,10x10] [--states 200]

Times one practical-controller tick (rows + QP, ``HerdingController.solve``) on the same
random states (flock 1-2 m out, dogs 0.4-0.9 m, random headings) with the paper's rows
between offset points (baseline) and with ``BodyRows`` placed (rows between body centres,
``DogSheepCollision.body_rows``), in the same process; prints medians and the ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from herding_ros.control.registry import ControlSpec, build_controller, make_policy
from herding_ros.core.row_modifiers import BodyRows
from herding_ros.core.unicycle import body_offsets, offset_points


def tick_times(n: int, m: int, states: int, bodies: bool) -> np.ndarray:
    rng = np.random.default_rng(0)
    spec = ControlSpec(
        controller='practical', dog_max_speed=0.3, collision_bodies='on' if bodies else 'off'
    )
    sheep = np.c_[rng.uniform(1.0, 2.0, (states, n, 2)), rng.uniform(-np.pi, np.pi, (states, n, 1))]
    dogs = np.c_[rng.uniform(0.4, 0.9, (states, m, 2)), rng.uniform(-np.pi, np.pi, (states, m, 1))]
    ctrl = build_controller(spec, n, m)
    make_policy(
        spec,
        offset_points(sheep[0], spec.offset_distance),
        offset_points(dogs[0], spec.offset_distance),
        ctrl,
    )
    bodies = ctrl.find(BodyRows)
    out, d_off = [], spec.offset_distance
    for s, d in zip(sheep, dogs):
        xs, xd = offset_points(s, d_off), offset_points(d, d_off)
        t0 = time.perf_counter()
        if bodies is not None:
            bodies.place(body_offsets(s, d_off), body_offsets(d, d_off))
        ctrl.solve(xs, xd)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sizes', default='2x2,5x3,10x10')
    ap.add_argument('--states', type=int, default=200)
    args = ap.parse_args()
    for size in args.sizes.split(','):
        n, m = (int(v) for v in size.split('x'))
        points = np.median(tick_times(n, m, args.states, bodies=False))
        bodies = np.median(tick_times(n, m, args.states, bodies=True))
        print(
            f'{n:3d} sheep x {m:3d} dogs: tick median {points:7.1f} us with point rows, '
            f'{bodies:7.1f} us with body rows ({bodies / points:.2f} x)',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
