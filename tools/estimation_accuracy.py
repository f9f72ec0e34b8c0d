"""Print the SheepModelEstimator's accuracy: 2 mm motion-capture noise at 100 Hz, dogs moving.

    .venv/bin/python tools/estimation_accuracy.py [--runs 100 --seconds 3]

Each run: 4 sheep following a true model (gains off the nominal), 2 dogs circling them,
poses with 2 mm noise and jittered stamps; the estimator starts from the nominal model.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

import numpy as np  # noqa: E402

from herding_ros import SheepModel, SheepModelEstimator  # noqa: E402
from test_estimation import TRUE, _flock  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=100)
    ap.add_argument('--seconds', type=float, default=3.0)
    args = ap.parse_args()
    worst = []
    for seed in range(args.runs):
        rng = np.random.default_rng(1000 + seed)
        est = SheepModelEstimator(4, 2, prior=SheepModel(), noise_std=0.01)
        for t, xs, xd in _flock(seed, seconds=args.seconds):
            est.update(t + rng.uniform(-2e-4, 2e-4), xs + rng.normal(0, 0.002, xs.shape),
                       xd + rng.normal(0, 0.002, xd.shape))
        m = est.model
        worst.append(max(abs(getattr(m, k) / getattr(TRUE, k) - 1) for k in ('k_s', 'k_g', 'k_d')))
    worst = np.array(worst) * 100
    print(f'{args.runs} runs, {args.seconds:g} s each: worst gain error median {np.median(worst):.2f} %, '
          f'95th percentile {np.percentile(worst, 95):.2f} %, max {worst.max():.2f} %; '
          f'within 5 % in {int((worst < 5).sum())} of {args.runs}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
