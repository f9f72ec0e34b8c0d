"""The Monte Carlo study of Tables I-II: grid of (sheep, dogs) cells x seeded runs.

``herding_montecarlo --sheep 2,4 --dogs 2,4 --runs 100 --collision both --seed 0 --out results/``

Each run's seed is derived from (study seed, n, m, run index), so any run can be
replayed alone (``--replay N_SHEEP N_DOGS SEED``) and the parallel output is the
serial output: tasks are computed independently and written in task order.
Each worker keeps one compiled controller and integrator per problem size.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing as mp
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from herding_ros.head_start import head_start
from herding_ros.initial_conditions import FAMILIES, random_scenario, run_seed
from herding_ros.scenario import CONTROLLERS, config_dir

#: The paper's Table I (no collision rows) and Table II (with), [n_sheep][n_dogs].
PAPER_GRID = (2, 4, 6, 8, 10)
PAPER_TABLES = {
    False: {2: [100, 100, 100, 100, 100], 4: [100, 100, 100, 100, 100],
            6: [100, 98, 100, 100, 100], 8: [100, 98, 100, 100, 98],
            10: [100, 98, 98, 100, 96]},
    True: {2: [72, 99, 99, 100, 100], 4: [62, 74, 90, 97, 100], 6: [28, 83, 99, 99, 100],
           8: [63, 82, 100, 100, 100], 10: [70, 79, 90, 91, 94]},
}
#: Breaches shallower than this (1 mm) are counted separately as grazes in summary.json:
#: still failures, but they show where h -> 0 meets the sampling period.
GRAZE = 1e-3
COLUMNS = ['scenario', 'controller', 'n_sheep', 'n_dogs', 'collision', 'run', 'seed', 'success',
           'collided', 'breach_time', 'closest_zone_margin', 'closest_dog_sheep', 'qp_failures',
           'max_dog_speed', 'dog_distance', 'max_slack', 'p1', 'p2', 'head_start', 'error']


@dataclass(frozen=True)
class Task:
    """One run of the study, fully described by its fields."""

    scenario: str
    controller: str
    n_sheep: int
    n_dogs: int
    collision: bool
    run: int
    seed: int


def paper_value(collision: bool, n_sheep: int, n_dogs: int) -> int | None:
    """The paper's success rate for a cell, or None outside its grid."""
    row = PAPER_TABLES[collision].get(n_sheep)
    if row is None or n_dogs not in PAPER_GRID:
        return None
    return row[PAPER_GRID.index(n_dogs)]


def load_config(path=None) -> dict:
    """The study's numbers: config/montecarlo.yaml, overridden by user files in order.

    ``path`` is one file, a list of files (later ones win) or None.
    """
    with open(config_dir() / 'montecarlo.yaml') as fh:
        config = yaml.safe_load(fh)
    paths = [] if path is None else [path] if isinstance(path, (str, Path)) else list(path)
    for one in paths:
        with open(one) as fh:
            user = yaml.safe_load(fh) or {}
        unknown = sorted(set(user) - set(config))
        if unknown:
            raise ValueError(f'{one}: unknown study keys {unknown}')
        config.update(user)
    return config


# -- one run -------------------------------------------------------------------------
_CACHE: dict = {}


def _cached(key, build):
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def scenario_for(task: Task, config: dict):
    """The Scenario a task runs (rebuilt from its seed)."""
    return random_scenario(task.scenario, task.n_sheep, task.n_dogs, task.seed, config,
                           controller=task.controller, collision=task.collision)


def simulate_task(task: Task, config: dict):
    """(scenario, trajectory, policy) of one task, reusing compiled objects per size."""
    from herding_ros.policies import build_controller, make_policy  # noqa: PLC0415
    from herding_ros.simulation import SheepIntegrator, simulate  # noqa: PLC0415
    scenario = scenario_for(task, config)
    n, m = task.n_sheep, task.n_dogs
    controller = None
    if task.controller != 'parked':
        key = ('ctrl', task.controller, n, m, task.collision, len(scenario.zones),
               scenario.dog_max_speed)
        controller = _cached(key, lambda: build_controller(scenario))
    integrator = _cached(('int', n, m), lambda: SheepIntegrator(scenario.model, n, m))
    policy = make_policy(scenario, controller)
    return scenario, simulate(scenario, policy, integrator), policy


def run_task(task: Task, config: dict) -> dict:
    """One CSV row: the task's identity, its outcome and the dogs' head start."""
    try:
        scenario, traj, policy = simulate_task(task, config)
    except ValueError as exc:          # e.g. no admissible p1, p2 at this initial state
        row = {c: None for c in COLUMNS}
        row.update(vars(task), success=False, collided=False, error=str(exc))
        return row
    row = outcome_row(task, traj, policy)
    # The run's integrator, reused after the run: simulate() sets its model before each use.
    row['head_start'] = head_start(scenario, _CACHE.get(('int', task.n_sheep, task.n_dogs)))
    return row


def outcome_row(task: Task, traj, policy) -> dict:
    """The CSV row of a simulated task."""
    ctrl = getattr(policy, 'controller', None)
    row = dict(vars(task))
    row.update({k: traj.metrics[k] for k in COLUMNS if k in traj.metrics})
    row['p1'] = getattr(ctrl, 'p1', None)
    row['p2'] = getattr(ctrl, 'p2', None)
    return row


def _worker(args):
    index, task, config = args
    return index, run_task(task, config)


# -- the study -----------------------------------------------------------------------
def make_tasks(sheep, dogs, runs, collisions, controllers, family, seed) -> list[Task]:
    """All tasks in output order: controller, collision, sheep, dogs, run."""
    return [Task(family, c, n, m, col, r, run_seed(seed, n, m, r))
            for c in controllers for col in collisions for n in sheep for m in dogs
            for r in range(runs)]


_LAST_DRAW = [0.0]


def _progress(done: int, total: int, start: float, stream=sys.stderr) -> None:
    """A one-line progress bar with runs/s and time left, redrawn at most twice a second."""
    now = time.perf_counter()
    if done < total and now - _LAST_DRAW[0] < 0.5:
        return
    _LAST_DRAW[0] = now
    elapsed = now - start
    rate = done / elapsed if elapsed > 0 else 0.0
    left = (total - done) / rate if rate > 0 else float('inf')
    width = 30
    bar = '#' * int(width * done / total) + '-' * (width - int(width * done / total))
    eta = f'{left:5.0f}s' if math.isfinite(left) else '    ?'
    stream.write(f'\r[{bar}] {done}/{total} runs  {rate:5.1f} runs/s  ETA {eta}')
    if done == total:
        stream.write('\n')
    stream.flush()


def run_study(tasks: list[Task], config: dict, workers: int = 1, progress: bool = True) -> list[dict]:
    """Rows for all tasks, in task order, whatever the number of workers."""
    jobs = [(i, t, config) for i, t in enumerate(tasks)]
    chunk = max(1, min(4, len(jobs) // (4 * workers) or 1))   # small: runs vary 100x in cost
    return map_in_order(_worker, jobs, workers, progress, chunk)


def map_in_order(worker, jobs: list, workers: int = 1, progress: bool = True,
                 chunk: int = 1) -> list:
    """``worker(job) -> (index, result)`` over jobs, results in index order, with a progress line.

    Serial with one worker; else a process pool (fork on Linux, so compiled objects
    cached by a worker stay in that worker) handing out ``chunk`` jobs at a time.
    """
    results: list = [None] * len(jobs)
    start = time.perf_counter()
    if workers <= 1:
        for done, job in enumerate(jobs, 1):
            i, result = worker(job)
            results[i] = result
            if progress:
                _progress(done, len(jobs), start)
        return results
    ctx = mp.get_context('fork' if sys.platform.startswith('linux') else 'spawn')
    with ctx.Pool(workers) as pool:
        for done, (i, result) in enumerate(pool.imap_unordered(worker, jobs, chunksize=chunk), 1):
            results[i] = result
            if progress:
                _progress(done, len(jobs), start)
    return results


def summarise(rows: list[dict]) -> dict:
    """Success and collision rates per (controller, collision, n, m) cell."""
    cells: dict = {}
    for r in rows:
        key = (r['controller'], bool(r['collision']), int(r['n_sheep']), int(r['n_dogs']))
        c = cells.setdefault(key, {'runs': 0, 'success': 0, 'collided': 0, 'qp_failure_runs': 0,
                                   'dog_distance': [], 'graze': 0, 'ahead': 0,
                                   'ahead_success': 0, 'behind': 0, 'behind_success': 0})
        c['runs'] += 1
        c['success'] += bool(r['success'])
        if r.get('head_start') is not None:       # older results.csv files lack the column
            side = 'ahead' if float(r['head_start']) >= 0 else 'behind'
            c[side] += 1
            c[f'{side}_success'] += bool(r['success'])
        margin = r.get('closest_zone_margin')
        c['graze'] += (not r['success'] and not r.get('error') and margin is not None
                       and float(margin) > -GRAZE)
        c['collided'] += bool(r['collided'])
        c['qp_failure_runs'] += bool(r.get('qp_failures'))
        if r.get('dog_distance') is not None:
            c['dog_distance'].append(float(r['dog_distance']))
    out = []
    for (ctrl, col, n, m), c in sorted(cells.items()):
        out.append({'controller': ctrl, 'collision': col, 'n_sheep': n, 'n_dogs': m,
                    'runs': c['runs'], 'success_rate': 100.0 * c['success'] / c['runs'],
                    'collision_rate': 100.0 * c['collided'] / c['runs'],
                    'qp_failure_runs': c['qp_failure_runs'],
                    'graze_rate': 100.0 * c['graze'] / c['runs'],
                    'mean_dog_distance': float(np.mean(c['dog_distance'])) if c['dog_distance']
                    else None,
                    'paper_success_rate': paper_value(col, n, m),
                    # Runs where some dog can (ahead) or no dog can (behind) reach the flock's
                    # entry point first, and how many of each the controller won (head_start.py).
                    **{k: c[k] for k in ('ahead', 'ahead_success', 'behind', 'behind_success')}})
    return {'cells': out}


def _comparison_lines(cells: dict, controllers: list[str], col: bool) -> list[str]:
    """Cell-by-cell counts (practical against each other controller) and dog effort."""
    lines = []
    grid = sorted({(n, m) for (_, c, n, m) in cells if c == col})
    if 'practical' in controllers:
        for other in (c for c in controllers if c != 'practical'):
            tally = {'better': 0, 'equal': 0, 'worse': 0}
            for n, m in grid:
                a, b = cells.get(('practical', col, n, m)), cells.get((other, col, n, m))
                if a and b:
                    d = a['success_rate'] - b['success_rate']
                    tally['better' if d > 0 else 'worse' if d < 0 else 'equal'] += 1
            lines.append(f"practical against {other}: better in {tally['better']} cells, "
                         f"equal in {tally['equal']}, worse in {tally['worse']}.")
        ok = sum(1 for n, m in grid if cells.get(('practical', col, n, m))
                 and cells[('practical', col, n, m)]['success_rate'] >= 95.0)
        lines.append(f'practical at or above 95 % in {ok} of {len(grid)} cells.')
    effort = []
    for ctrl in controllers:
        dist = [cells[k]['mean_dog_distance'] for k in cells
                if k[0] == ctrl and k[1] == col and cells[k]['mean_dog_distance'] is not None]
        if dist:
            effort.append(f'{ctrl} {np.mean(dist):.2f} m')
    if effort:
        lines.append('Dog effort (distance driven per dog per run, mean over cells): '
                     + ', '.join(effort) + '.')
    return lines + [''] if lines else []


def _head_start_lines(cells: dict, controllers: list[str], col: bool, sheep, dogs) -> list[str]:
    """Success split by the dogs' head start (head_start.py): totals, then a table per cell."""
    parts, counts = [], None
    for ctrl in controllers:
        sel = [c for k, c in cells.items() if k[0] == ctrl and k[1] == col]
        tot = {k: sum(c.get(k, 0) for c in sel)
               for k in ('ahead', 'ahead_success', 'behind', 'behind_success')}
        if not tot['ahead'] + tot['behind']:
            continue
        counts = counts or tot
        parts.append(f"{ctrl} {tot['ahead_success']} / {tot['behind_success']}")
    if not parts:
        return []
    lines = [f"Dogs' head start (can the nearest dog, at full speed, reach the point where the "
             f"undisturbed flock first breaches before it does? `head_start.py`): yes in "
             f"{counts['ahead']} runs, no in {counts['behind']}.  Runs won, yes / no: "
             + ', '.join(parts) + '.', '',
             'Runs per cell where some dog can get there first, then how many of those each '
             'controller won (' + ' / '.join(controllers) + '):', '']

    def entry(n, m):
        vals = [cells.get((c, col, n, m)) for c in controllers]
        first = next((v for v in vals if v), None)
        return '-' if first is None else f"{first.get('ahead', 0)}: " + ' / '.join(
            str(v.get('ahead_success', 0)) if v else '-' for v in vals)
    return lines + _grid(sheep, dogs, entry) + ['']


def _grid(sheep, dogs, entry) -> list[str]:
    """A markdown table in the paper's layout: sheep down, dogs across, ``entry(n, m)`` text."""
    lines = ['| N_S \\ N_D | ' + ' | '.join(str(m) for m in dogs) + ' |',
             '|---|' + '---|' * len(dogs)]
    for n in sheep:
        lines.append(f'| **{n}** | ' + ' | '.join(entry(n, m) for m in dogs) + ' |')
    return lines


def tables_markdown(summary: dict, sheep, dogs, family: str, command: str) -> str:
    """The paper's table layout: one table per collision setting, controllers side by side.

    Each entry reads ``ours`` per controller, then ``(paper)`` where the paper has a value.
    """
    cells = {(c['controller'], c['collision'], c['n_sheep'], c['n_dogs']): c
             for c in summary['cells']}
    controllers = sorted({c[0] for c in cells}, key=lambda c: CONTROLLERS.index(c))
    lines = [f'Scenario family: `{family}`.  Command: `{command}`', '']
    for col in sorted({c[1] for c in cells}):
        label = 'Table II (with collision avoidance)' if col else 'Table I (no collision avoidance)'
        lines.append(f'### {label}: success % as ' + ' / '.join(controllers)
                     + (' (paper)' if family == 'adversarial' else ''))
        lines.append('')

        def entry(n, m):
            vals = [cells.get((c, col, n, m)) for c in controllers]
            text = ' / '.join(f"{v['success_rate']:.0f}" if v else '-' for v in vals)
            pv = paper_value(col, n, m)
            return text + (f' ({pv})' if family == 'adversarial' and pv is not None else '')
        lines.extend(_grid(sheep, dogs, entry))
        lines.append('')
        for ctrl in controllers:
            sel = [c for c in summary['cells'] if c['collision'] == col and c['controller'] == ctrl]
            failed = sum(c['runs'] * (100 - c['success_rate']) / 100 for c in sel)
            grazed = sum(c['runs'] * c.get('graze_rate', 0) / 100 for c in sel)
            if failed:
                lines.append(f'{ctrl}: {failed:.0f} failed runs, of which {grazed:.0f} are grazes '
                             f'(deepest breach < {GRAZE * 1e3:g} mm).')
        lines.append('')
        lines.extend(_comparison_lines(cells, controllers, col))
        lines.extend(_head_start_lines(cells, controllers, col, sheep, dogs))
        collided = [c for c in summary['cells'] if c['collision'] == col and c['collision_rate'] > 0]
        if collided:
            lines.append('Cells with dog-sheep collisions (% of runs): ' + ', '.join(
                f"{c['controller']} {c['n_sheep']}v{c['n_dogs']}: {c['collision_rate']:.0f}"
                for c in collided))
            lines.append('')
    return '\n'.join(lines)


def read_rows(path: Path) -> list[dict]:
    """Rows of a results.csv with their types restored (for re-rendering tables)."""
    def value(key, text):
        if text == '':
            return None
        if key in ('success', 'collided', 'collision'):
            return text == 'True'
        if key in ('scenario', 'controller', 'error'):
            return text
        if key in ('n_sheep', 'n_dogs', 'run', 'seed', 'qp_failures'):
            return int(text)
        return float(text)
    with open(path, newline='') as fh:
        return [{k: value(k, v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_outputs(out: Path, rows, summary, sheep, dogs, family, command, meta) -> None:
    """results.csv, summary.json, tables.md, success_heatmap.png."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'results.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r.get(k) for k in COLUMNS})
    with open(out / 'summary.json', 'w') as fh:
        json.dump({**meta, **summary}, fh, indent=2)
    (out / 'tables.md').write_text(tables_markdown(summary, sheep, dogs, family, command) + '\n')
    from herding_ros.plotting import plot_heatmaps  # noqa: PLC0415
    panels = []
    for ctrl in sorted({c['controller'] for c in summary['cells']}):
        for col in sorted({c['collision'] for c in summary['cells']}):
            grid = np.full((len(sheep), len(dogs)), np.nan)
            for c in summary['cells']:
                if c['controller'] == ctrl and c['collision'] == col:
                    grid[sheep.index(c['n_sheep']), dogs.index(c['n_dogs'])] = c['success_rate']
            panels.append((f"{family}, {ctrl}, collision {'on' if col else 'off'}", grid))
    plot_heatmaps(panels, sheep, dogs, out / 'success_heatmap.png')


# -- command line --------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated integers, got {text!r}') from None
    if not values:
        raise argparse.ArgumentTypeError('the grid is empty')
    if any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f'counts must be >= 1, got {text!r}')
    return values


def _controllers(text: str) -> list[str]:
    values = [v.strip() for v in text.split(',') if v.strip()]
    bad = [v for v in values if v not in CONTROLLERS]
    if not values or bad:
        raise argparse.ArgumentTypeError(f'unknown controller {bad or text!r}; choose from '
                                         f'{", ".join(CONTROLLERS)} (comma-separated)')
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='herding_montecarlo', description=__doc__.split('\n')[0])
    p.add_argument('--sheep', type=_int_list, default=[2, 4, 6, 8, 10])
    p.add_argument('--dogs', type=_int_list, default=[2, 4, 6, 8, 10])
    p.add_argument('--runs', type=int, default=100)
    p.add_argument('--collision', choices=['on', 'off', 'both'], default='both')
    p.add_argument('--controller', type=_controllers, default=['paper'],
                   help='paper, parked or practical; comma-separated to compare')
    p.add_argument('--scenario', choices=FAMILIES, default='adversarial')
    p.add_argument('--config', action='append', default=None,
                   help='YAML overriding config/montecarlo.yaml (repeat: later files win)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--workers', type=int, default=1)
    p.add_argument('--out', default='results')
    p.add_argument('--no-progress', action='store_true')
    p.add_argument('--render', metavar='DIR', default=None,
                   help='rebuild summary.json, tables.md and the heatmap from DIR/results.csv')
    p.add_argument('--replay', nargs=3, type=int, metavar=('N_SHEEP', 'N_DOGS', 'SEED'),
                   help='re-simulate one run (seed from results.csv) and draw it')
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f'--runs must be >= 1, got {args.runs}')
    if args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')
    try:
        config = load_config(args.config)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        parser.error(f'--config: {exc}')
    collisions = {'on': [True], 'off': [False], 'both': [False, True]}[args.collision]
    out = Path(args.out)
    if args.replay:
        return replay(args, config, collisions, out)
    if args.render:
        return render(Path(args.render), argv)
    tasks = make_tasks(args.sheep, args.dogs, args.runs, collisions, args.controller,
                       args.scenario, args.seed)
    start = time.perf_counter()
    rows = run_study(tasks, config, args.workers, progress=not args.no_progress)
    elapsed = time.perf_counter() - start
    summary = summarise(rows)
    command = 'herding_montecarlo ' + ' '.join(argv if argv is not None else sys.argv[1:])
    meta = {'command': command, 'scenario': args.scenario, 'seed': args.seed, 'runs': args.runs,
            'workers': args.workers, 'elapsed_s': elapsed, 'runs_per_second': len(tasks) / elapsed,
            'config': config}
    write_outputs(out, rows, summary, args.sheep, args.dogs, args.scenario, command, meta)
    print(tables_markdown(summary, args.sheep, args.dogs, args.scenario, command))
    print(f'{len(tasks)} runs in {elapsed:.1f} s: {len(tasks) / elapsed:.2f} runs/s '
          f'with {args.workers} worker(s); outputs in {out}/')
    return 0


def render(folder: Path, argv) -> int:
    """Re-render a finished study's summary, tables and heatmap without simulating."""
    rows = read_rows(folder / 'results.csv')
    if not rows:
        raise SystemExit(f'{folder}/results.csv has no rows')
    meta_path = folder / 'summary.json'
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    meta.pop('cells', None)
    sheep = sorted({r['n_sheep'] for r in rows})
    dogs = sorted({r['n_dogs'] for r in rows})
    family = rows[0]['scenario']
    command = meta.get('command', 'herding_montecarlo ' + ' '.join(argv or []))
    summary = summarise(rows)
    write_outputs(folder, rows, summary, sheep, dogs, family, command, meta)
    print(tables_markdown(summary, sheep, dogs, family, command))
    return 0


def replay(args, config, collisions, out: Path) -> int:
    """Re-simulate runs with the given seed, print their rows, draw their trajectories."""
    from herding_ros.plotting import plot_trajectory  # noqa: PLC0415
    n, m, seed = args.replay
    for ctrl in args.controller:
        for col in collisions:
            task = Task(args.scenario, ctrl, n, m, col, -1, seed)
            scenario, traj, policy = simulate_task(task, config)
            row = outcome_row(task, traj, policy)
            name = f"replay_{args.scenario}_{ctrl}_{'col' if col else 'nocol'}_{n}v{m}_{seed}.png"
            path = plot_trajectory(scenario, traj, out / name)
            print(json.dumps(row))
            print(f'trajectory: {path}')
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
