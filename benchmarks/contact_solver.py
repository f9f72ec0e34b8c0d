"""Robot contact: the projection in sim/contact.py against pymunk (Chipmunk2D), same pushes.

    .venv/bin/python benchmarks/contact_solver.py [--robots 8] [--steps 3000] [--seed 0]

Both move ``--robots`` discs of 0.07 m on the table, each driven at 0.3 m/s towards a
target that jumps every 2 s (so robots meet head-on, push, pile up and slide along
walls), at the arena loop's sub-step (4 ms).  The projection moves the centres and
resolves; pymunk gets the same velocities on dynamic bodies (no rotation, no
friction, static wall segments) and steps its solver.  Printed for each: the deepest
overlap between two bodies and beyond a wall over the run (what "no two bodies ever
closer than 2 x robot_radius" measures), and the time per sub-step, with the ratio
in the same process.  pymunk is not a dependency: ``pip install pymunk`` to run it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from herding_ros.core.barriers import TABLE
from herding_ros.sim.contact import Bodies

R, SPEED, H = 0.07, 0.3, 0.004


def _targets(rng, robots: int, steps: int) -> np.ndarray:
    xmin, xmax, ymin, ymax = TABLE
    every = int(2.0 / H)
    picks = rng.uniform([xmin, ymin], [xmax, ymax], (steps // every + 1, robots, 2))
    return np.repeat(picks, every, axis=0)[:steps]


def _velocity(centres: np.ndarray, target: np.ndarray) -> np.ndarray:
    way = target - centres
    dist = np.linalg.norm(way, axis=1, keepdims=True)
    return SPEED * way / np.maximum(dist, 0.05)


def _overlaps(centres: np.ndarray) -> tuple[float, float]:
    xmin, xmax, ymin, ymax = TABLE
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    iu = np.triu_indices(len(centres), 1)
    pair = max(0.0, 2 * R - float(d[iu].min()))
    wall = max(
        0.0,
        float(
            np.max(
                [
                    xmin + R - centres[:, 0],
                    centres[:, 0] - (xmax - R),
                    ymin + R - centres[:, 1],
                    centres[:, 1] - (ymax - R),
                ]
            )
        ),
    )
    return pair, wall


def _start(rng, robots: int) -> np.ndarray:
    xmin, xmax, ymin, ymax = TABLE
    placed: list = []
    while len(placed) < robots:
        p = rng.uniform([xmin + R, ymin + R], [xmax - R, ymax - R])
        if all(np.hypot(*(p - q)) > 2 * R + 0.01 for q in placed):
            placed.append(p)
    return np.array(placed)


def projection(start: np.ndarray, targets: np.ndarray):
    bodies = Bodies(len(start), R, TABLE)
    centres = start.copy()
    worst = [0.0, 0.0]
    t0 = time.perf_counter()
    for target in targets:
        centres += H * _velocity(centres, target)
        bodies.resolve(centres)
        worst = np.maximum(worst, _overlaps(centres))
    return worst, (time.perf_counter() - t0) / len(targets)


def chipmunk(start: np.ndarray, targets: np.ndarray):
    import pymunk

    space = pymunk.Space()
    xmin, xmax, ymin, ymax = TABLE
    corners = [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
    for a, b in zip(corners, corners[1:] + corners[:1]):
        wall = pymunk.Segment(space.static_body, a, b, 0.0)
        wall.friction = 0.0
        space.add(wall)
    bodies = []
    for x, y in start:
        body = pymunk.Body(1.0, float('inf'))  # no rotation
        body.position = (float(x), float(y))
        shape = pymunk.Circle(body, R)
        shape.friction = 0.0
        space.add(body, shape)
        bodies.append(body)
    worst = [0.0, 0.0]
    t0 = time.perf_counter()
    for target in targets:
        centres = np.array([b.position for b in bodies])
        for body, v in zip(bodies, _velocity(centres, target)):
            body.velocity = (float(v[0]), float(v[1]))
        space.step(H)
        worst = np.maximum(worst, _overlaps(np.array([b.position for b in bodies])))
    return worst, (time.perf_counter() - t0) / len(targets)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--robots', type=int, default=8)
    p.add_argument('--steps', type=int, default=3000)
    p.add_argument('--seed', type=int, default=0)
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    start = _start(rng, args.robots)
    targets = _targets(rng, args.robots, args.steps)
    (pair, wall), cost = projection(start, targets)
    print(
        f'projection: deepest overlap {pair * 1e3:.4f} mm between bodies, '
        f'{wall * 1e3:.4f} mm into a wall; {cost * 1e6:.1f} us per sub-step'
    )
    try:
        (pair_c, wall_c), cost_c = chipmunk(start, targets)
    except ImportError:
        print('pymunk: not installed (pip install pymunk)')
        return 0
    print(
        f'pymunk:     deepest overlap {pair_c * 1e3:.4f} mm between bodies, '
        f'{wall_c * 1e3:.4f} mm into a wall; {cost_c * 1e6:.1f} us per sub-step'
    )
    print(f'time per sub-step, projection / pymunk: {cost / cost_c:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
