"""Print the SheepModelEstimator's accuracy: 2 mm motion-capture noise at 100 Hz, dogs moving.

    .venv/bin/python tools/estimation_accuracy.py [--runs 100 --seconds 3 --frames 11
                                                   --noise 0.002 --sheep 4 --gain-scale 1]

Each run: 4 sheep following a true model (gains off the nominal), 2 dogs circling them,
poses with 2 mm noise and jittered stamps; the estimator starts from the nominal model.
``--noise`` (m), ``--sheep`` and ``--gain-scale`` (the true k_S, k_G, k_D times it) vary
the flock.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

import numpy as np
from test_estimation import TRUE, _flock

from herding_ros import SheepModel, SheepModelEstimator
from herding_ros.cli import OneLineParser, exit_code


def main(argv: list[str] | None = None) -> int:
    return exit_code(_run, argv)  # a bad argument: one line, code 2


def _run(argv: list[str] | None) -> int:
    ap = OneLineParser(prog='estimation_accuracy', description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=100)
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument(
        '--frames',
        type=int,
        default=None,
        help="frames of the velocity fit (odd, >= 5; default: the estimator's)",
    )
    ap.add_argument('--noise', type=float, default=0.002)
    ap.add_argument('--sheep', type=int, default=4)
    ap.add_argument('--gain-scale', type=float, default=1.0)
    args = ap.parse_args(argv)
    if args.runs < 1 or args.seconds <= 0:
        ap.error(f'--runs must be >= 1 and --seconds > 0, got {args.runs} and {args.seconds}')
    if not (args.noise >= 0 and args.sheep >= 1 and args.gain_scale > 0):
        ap.error(
            f'--noise must be >= 0, --sheep >= 1, --gain-scale > 0, got {args.noise}, '
            f'{args.sheep}, {args.gain_scale}'
        )
    frames = {} if args.frames is None else {'frames': args.frames}
    try:
        SheepModelEstimator(4, 2, **frames)
    except ValueError as exc:
        ap.error(str(exc))
    scale = args.gain_scale
    true = SheepModel(
        k_s=TRUE.k_s * scale,
        k_g=TRUE.k_g * scale,
        k_d=TRUE.k_d * scale,
        r_s=TRUE.r_s,
        goal=TRUE.goal,
    )
    n = args.sheep
    worst = []
    for seed in range(args.runs):
        rng = np.random.default_rng(1000 + seed)
        est = SheepModelEstimator(n, 2, prior=SheepModel(), noise_std=0.01, **frames)
        for t, xs, xd in _flock(seed, seconds=args.seconds, n=n, model=true):
            est.update(
                t + rng.uniform(-2e-4, 2e-4),
                xs + rng.normal(0, args.noise, xs.shape),
                xd + rng.normal(0, args.noise, xd.shape),
            )
        m = est.model
        worst.append(max(abs(getattr(m, k) / getattr(true, k) - 1) for k in ('k_s', 'k_g', 'k_d')))
    worst = np.array(worst) * 100
    print(
        f'{args.runs} runs, {args.seconds:g} s each, {est.frames}-frame fit: worst gain error '
        f'median {np.median(worst):.2f} %, 95th percentile {np.percentile(worst, 95):.2f} %, '
        f'max {worst.max():.2f} %; within 5 % in {int((worst < 5).sum())} of {args.runs}'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
