"""Cost of one SheepModelEstimator.update at 10 sheep x 10 dogs (goal: under 50 us).

    .venv/bin/python benchmarks/estimator_update.py [--sheep 10 --dogs 10]

Prints the median and p99 of update() over 3,000 frames, beside one evaluation of
the sheep model (SheepModel.velocity) at the same size in the same process.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from herding_ros import SheepModel
from herding_ros.core.estimation import SheepModelEstimator


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sheep', type=int, default=10)
    ap.add_argument('--dogs', type=int, default=10)
    ap.add_argument('--frames', type=int, default=3000)
    args = ap.parse_args()
    n, m = args.sheep, args.dogs
    rng = np.random.default_rng(0)
    xs0 = rng.uniform(-1, 1, (n, 2)) * 2
    xd0 = rng.uniform(-3, 3, (m, 2))
    frames = [
        (
            k / 100.0,
            xs0 + 0.001 * k + rng.normal(0, 0.002, (n, 2)),
            xd0 + rng.normal(0, 0.002, (m, 2)),
        )
        for k in range(args.frames)
    ]
    est = SheepModelEstimator(n, m)
    times = []
    for t, xs, xd in frames:
        t0 = time.perf_counter()
        est.update(t, xs, xd)
        times.append(time.perf_counter() - t0)
    times = np.array(times[est.frames :]) * 1e6
    model = SheepModel()
    base = []
    for _, xs, xd in frames[:1000]:
        t0 = time.perf_counter()
        model.velocity(xs, xd)
        base.append(time.perf_counter() - t0)
    base_us = float(np.median(base)) * 1e6
    print(
        f'{n} sheep x {m} dogs: update median {np.median(times):.1f} us, '
        f'p99 {np.percentile(times, 99):.1f} us; one model evaluation {base_us:.1f} us '
        f'(ratio {np.median(times) / base_us:.1f}x)'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
