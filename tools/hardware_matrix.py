"""Print the hardware-conditions table: scenario files x dog caps x control rates.

    .venv/bin/python tools/hardware_matrix.py                 # the core loop
    .venv/bin/python tools/hardware_matrix.py --ros           # herding_sim over ROS topics

A run is held when no sheep entered a zone and no dog touched anything (a dog, a sheep
robot, a wall: sim/contact.py).

Every agent is a Khepera robot capped like the dogs (sheep_max_speed = dog_max_speed),
with 2 mm motion-capture noise, 50 ms latency and 10 % dropped frames together.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from herding_ros import load_scenario, simulate
from herding_ros.cli import OneLineParser

ROOT = Path(__file__).resolve().parents[1]
STRESS = dict(mocap_noise=0.002, mocap_latency=0.05, mocap_drop=0.1)


def _metre(value) -> str:
    return '-' if value is None else f'{value:.3f}'


def main(argv=None) -> int:
    p = OneLineParser(prog='hardware_matrix', description=__doc__.split('\n')[0])
    p.add_argument('--files', default='arena,fig4_1v1,fig5_1v2')
    p.add_argument('--caps', default='0.2,0.3,0.5,1.0')
    p.add_argument('--rates', default='20,50')
    p.add_argument('--ros', action='store_true', help='run herding_sim (ROS topics) instead')
    args = p.parse_args(argv)
    if args.ros:
        from herding_ros.nodes.herding_sim import isolate, run_arena

        isolate()
    print(
        '| scenario | dog cap [m/s] | rate [Hz] | held | closest to a zone [m] | '
        'closest dog-sheep [m] | closest dog-dog [m] | closest sheep-sheep [m] | '
        'contacts (dog / sheep only) |'
    )
    print('|---|---|---|---|---|---|---|---|---|')
    held = total = 0
    for name, cap, rate in itertools.product(
        args.files.split(','), map(float, args.caps.split(',')), map(float, args.rates.split(','))
    ):
        sc = load_scenario(ROOT / 'config' / f'{name}.yaml').with_(
            **STRESS, dog_max_speed=cap, sheep_max_speed=cap, control_rate=rate
        )
        m = run_arena(sc).metrics if args.ros else simulate(sc, sc.policy()).metrics
        ok = m['success'] and not m['collided']
        held += ok
        total += 1
        dog = m['contacts_dog_dog'] + m['contacts_dog_sheep'] + m['contacts_dog_wall']
        sheep = m['contacts_sheep_sheep'] + m['contacts_sheep_wall']
        print(
            f'| {name} | {cap:g} | {rate:g} | {"yes" if ok else "NO"} | '
            f'{m["closest_zone_margin"]:+.3f} | {m["closest_dog_sheep"]:.3f} | '
            f'{_metre(m["closest_dog_dog"])} | {_metre(m["closest_sheep_sheep"])} | '
            f'{dog} / {sheep} |',
            flush=True,
        )
    print(f'\nheld {held} of {total}')
    return 0 if held == total else 1


if __name__ == '__main__':
    sys.exit(main())
