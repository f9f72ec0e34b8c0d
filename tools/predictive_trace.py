"""Rerun the runs an oracle plan wins and the predictive controller loses, changed one way each.

    .venv/bin/python tools/predictive_trace.py --study DIR [--variant NAME=SPEC ...] [--seed S ...]

DIR is a finished study with predictive rows on which ``herding_oracle --study DIR`` has
run (its oracle.csv).  A variant's SPEC joins with '+' any of:

    KEY=VALUE     a predictive setting (``iterations=10``, ``block_time=0.5``, ``rho=1e-5``)
    oracle-start  the planner's first plan is the oracle's defence (averaged per block)
    no-filter     the command is the plan's first velocity: the CBF-QP does not filter it
    full-speed    the plan may use the whole speed disc, not the filter's octagon

and the table gives each run's closest zone margin per variant (> 0: held).  The last
two take away the barrier's last word; they say what it costs, not a controller to use.
"""

from __future__ import annotations

import csv
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from herding_ros.cli import OneLineParser, exit_code
from herding_ros.control.registry import make_policy
from herding_ros.core.limits import cap_speed
from herding_ros.core.planner import PredictiveSettings
from herding_ros.core.row_modifiers import OCTAGON_APOTHEM
from herding_ros.sim.simulation import simulate
from herding_ros.study.oracle import best_defence
from herding_ros.study.tasks import COMPILED, Task, believed_and_true, simulate_task

VARIANTS = {
    'as is': '',
    'time (10 iterations, no budget)': 'iterations=10+budget=10',
    'horizon 2 s': 'block_time=0.2',
    'finer blocks (20 x 0.05 s)': 'blocks=20+block_time=0.05',
    'weak reference (rho 1e-5)': 'rho=1e-5',
    'oracle start': 'oracle-start',
    'oracle start, rho 1e-5, 10 iterations': 'oracle-start+rho=1e-5+iterations=10+budget=10',
    'no filter, full speed': 'no-filter+full-speed',
    'no filter, full speed, oracle start': 'no-filter+full-speed+oracle-start',
    'all of these': 'no-filter+full-speed+oracle-start+rho=1e-5+iterations=10+budget=10',
}


def parse_variant(spec: str) -> tuple[dict, set[str]]:
    """(predictive settings, flags) of a SPEC; a bad part raises ValueError naming it."""
    settings, flags = {}, set()
    for part in filter(None, spec.split('+')):
        if '=' in part:
            key, value = part.split('=', 1)
            settings[key] = int(value) if value.isdigit() else float(value)
        elif part in ('oracle-start', 'no-filter', 'full-speed'):
            flags.add(part)
        else:
            raise ValueError(f'unknown variant part {part!r}')
    return settings, flags


def named_variants(texts: list[str]) -> dict[str, str]:
    """{NAME: SPEC} of ``--variant NAME=SPEC`` arguments; a text without '=' is refused."""
    out = {}
    for text in texts:
        if '=' not in text:
            raise ValueError(f'a variant is NAME=SPEC, got {text!r}')
        name, spec = text.split('=', 1)
        out[name] = spec
    return out


def traced_runs(study: Path) -> list[dict]:
    """The study's predictive rows lost in runs that an oracle plan defended."""
    won = {
        (o['n_sheep'], o['n_dogs'], o['seed'])
        for o in csv.DictReader(open(study / 'oracle.csv'))
        if o['defended'] == 'True' and o['planned'] == 'True'
    }
    return [
        r
        for r in csv.DictReader(open(study / 'results.csv'))
        if r['controller'] == 'predictive'
        and r['success'] != 'True'
        and (r['n_sheep'], r['n_dogs'], r['seed']) in won
    ]


#: The oracle's defence per (run, horizons, study config): every oracle-start variant of a
#: run starts from the same plan, solved once.
_ORACLE_PLANS: dict = {}


def oracle_plan(task: Task, config: dict, horizons) -> np.ndarray | None:
    """The oracle's defence of the run, (ticks, m, 2) velocities (None if it finds none)."""
    key = (
        replace(task, controller='practical'),
        tuple(horizons),
        json.dumps(config, sort_keys=True),
    )
    if key not in _ORACLE_PLANS:
        scenario, traj, policy = simulate_task(key[0], config)
        plan, _ = best_defence(
            scenario,
            horizons,
            COMPILED.integrator(scenario),
            policy.controller,
            practical_run=traj.dog_velocity,
        )
        _ORACLE_PLANS[key] = np.asarray(plan.u) if plan.defended else None
    return _ORACLE_PLANS[key]


def as_blocks(u: np.ndarray, blocks: int, per_block: int) -> np.ndarray:
    """Per-tick velocities averaged into ``blocks`` blocks of ``per_block`` ticks (the last
    block repeated where the plan is shorter)."""
    out = [
        u[i * per_block : (i + 1) * per_block].mean(axis=0)
        for i in range(blocks)
        if i * per_block < len(u)
    ]
    return np.array(out + [out[-1]] * (blocks - len(out)))


def margin(row: dict, config: dict, spec: str, horizons) -> float:
    """Closest zone margin of the row's run with the predictive controller changed by spec."""
    settings, flags = parse_variant(spec)
    study_config = config
    config = {**config, 'predictive': {**config.get('predictive', {}), **settings}}
    task = Task(
        row['scenario'],
        'predictive',
        int(row['n_sheep']),
        int(row['n_dogs']),
        row['collision'] == 'True',
        int(row['run']),
        int(row['seed']),
    )
    belief, scenario = believed_and_true(task, config)
    controller = COMPILED.controller(belief)
    policy = make_policy(belief, belief.sheep, belief.dogs, controller)
    planner, cap = policy.planner, float(scenario.dog_max_speed)
    if 'full-speed' in flags:
        planner.vmax = cap
    if 'oracle-start' in flags:
        per = max(1, int(round(planner.settings.block_time * scenario.control_rate)))
        u = oracle_plan(task, study_config, horizons)
        start = None if u is None else as_blocks(u, planner.settings.blocks, per)
        shifted = planner.warm_start

        def first(*args):  # the first tick starts from the oracle's plan
            planner.warm_start = shifted
            return shifted(*args) if start is None else start

        planner.warm_start = first
    run = policy
    if 'no-filter' in flags:
        top = cap if 'full-speed' in flags else OCTAGON_APOTHEM * cap

        def run(sheep, dogs):
            out = policy(sheep, dogs)
            return replace(out, u=cap_speed(policy.last_plan.u[0], top))

        run.controller = controller
    traj = simulate(scenario, run, COMPILED.integrator(scenario))
    return float(traj.metrics['closest_zone_margin'])


def main(argv=None) -> int:
    return exit_code(_run, argv)  # a bad argument: one line, code 2


def _run(argv) -> int:
    p = OneLineParser(prog='predictive_trace', description=__doc__.split('\n')[0])
    p.add_argument('--study', type=Path, required=True)
    p.add_argument(
        '--variant',
        action='append',
        metavar='NAME=SPEC',
        help='a variant to run (repeatable; default: the built-in list)',
    )
    p.add_argument(
        '--seed',
        type=int,
        action='append',
        help='trace only the runs of these seeds (repeatable; default: all)',
    )
    p.add_argument(
        '--horizon',
        type=float,
        action='append',
        help="the oracle's horizons for oracle-start [s] (default 1)",
    )
    args = p.parse_args(argv)
    try:
        variants = named_variants(args.variant) if args.variant else VARIANTS
        config = json.loads((args.study / 'study.json').read_text())['config']
        for spec in variants.values():  # every setting checked before the first rerun
            PredictiveSettings.from_dict({**config.get('predictive', {}), **parse_variant(spec)[0]})
        rows = [
            r for r in traced_runs(args.study) if args.seed is None or int(r['seed']) in args.seed
        ]
    except (OSError, ValueError, KeyError) as exc:
        p.error(str(exc))
    horizons = tuple(args.horizon or (1.0,))
    print('| run | head start [s] | ' + ' | '.join(variants) + ' |')
    print('|---' * (len(variants) + 2) + '|')
    for row in rows:
        cells = [f'{margin(row, config, spec, horizons):+.3f}' for spec in variants.values()]
        print(
            f'| {row["n_sheep"]} v {row["n_dogs"]} {row["seed"]} | '
            f'{float(row["head_start"]):+.3f} | ' + ' | '.join(cells) + ' |',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
