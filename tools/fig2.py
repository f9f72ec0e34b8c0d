"""The paper's Fig. 2 layouts in the core loop, centralized and team kinds side by side.

    .venv/bin/python tools/fig2.py [--out docs/figures] [--controllers paper,distributed,allocated]
                                   [--set KEY=VALUE ...]

Runs config/fig2a_3v3.yaml, fig2b_3v5_collisions.yaml and fig2c_3v3_two_zones.yaml with each
controller kind, writes one picture per run (``<out>/<file>_<kind>.png``, the paper's
colours) and prints a table: held or not, closest zone margin, closest dog-sheep distance,
the dogs' total effort (sum of |u| dt) and QP failures.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from herding_ros.sim.plotting import plot_trajectory
from herding_ros.sim.scenario import config_dir, load_scenario
from herding_ros.sim.simulation import simulate

FILES = ('fig2a_3v3', 'fig2b_3v5_collisions', 'fig2c_3v3_two_zones')


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--out', default='docs/figures')
    p.add_argument('--controllers', default='paper,distributed,allocated')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(
        '| layout | controller | held | closest zone margin m | closest dog-sheep m '
        '| dog effort m | QP failures |'
    )
    print('|---|---|---|---|---|---|---|')
    for name in FILES:
        for kind in args.controllers.split(','):
            sc = load_scenario(config_dir() / f'{name}.yaml').with_sets(
                [f'controller={kind}', *args.set]
            )
            with warnings.catch_warnings():
                warnings.simplefilter('ignore', RuntimeWarning)
                traj = simulate(sc, sc.policy())
            m = traj.metrics
            plot_trajectory(sc, traj, out / f'{name}_{kind}.png', f'{name}: {kind}')
            print(
                f'| {name} | {kind} | {"yes" if m["success"] else "NO"} '
                f'| {m["closest_zone_margin"]:+.3f} | {m["closest_dog_sheep"]:.3f} '
                f'| {m["dog_effort"]:.2f} | {m["qp_failures"]} |'
            )


if __name__ == '__main__':
    main()
