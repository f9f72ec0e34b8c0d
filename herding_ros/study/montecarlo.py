"""herding_montecarlo: the Monte Carlo study of Tables I-II, a grid of (sheep, dogs) cells.

``herding_montecarlo --sheep 2,4 --dogs 2,4 --runs 100 --collision both --seed 0 --out results/``

Before the first run the whole config is checked and ``--out`` is made writable;
each run is recorded as it finishes (``study.db``, store.py), so Ctrl-C, a kill
or a full disk keeps every finished run and ``--resume DIR`` completes the stored
study (its own options and config, refusing changed ones) with the same results.csv.
Any run can be replayed alone (``--replay N_SHEEP N_DOGS SEED``).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import signal
import sqlite3
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import yaml

from herding_ros.cli import OneLineParser, require_writable
from herding_ros.control.registry import KINDS
from herding_ros.study.backends import BACKENDS, BackendError, WorkerDied, make_backend
from herding_ros.study.config import MAX_MODEL_ERROR, load_config
from herding_ros.study.families import DEFAULT_CELLS, FAMILIES, MODELS, PAPER_CELLS
from herding_ros.study.results import iter_rows, summarise, variant
from herding_ros.study.store import VERSION, FolderLock, StoreError, StudyStore
from herding_ros.study.tables import tables_markdown, variants
from herding_ros.study.tasks import (
    Task,
    believed_and_true,
    iter_tasks,
    outcome_row,
    run_task,
    simulate_task,
)

#: Refused above these, by name: a typo must not start a study that cannot end.
MAX_AGENTS = 1000
MAX_RUNS = 1_000_000
MAX_WORKERS = 1024
MAX_SEED = 2**63 - 1


# -- progress ------------------------------------------------------------------------
class Progress:
    """A one-line progress bar with runs/s and time left, redrawn at most twice a second."""

    def __init__(self, total: int, done: int = 0, stream=sys.stderr) -> None:
        self.total, self.first, self.stream = total, done, stream
        self.start = self.last = time.perf_counter()

    def __call__(self, done: int) -> None:
        now = time.perf_counter()
        if done < self.total and now - self.last < 0.5:
            return
        self.last = now
        elapsed = now - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        left = (self.total - done) / rate if rate > 0 else float('inf')
        width = 30
        filled = int(width * done / self.total)
        eta = f'{left:5.0f}s' if math.isfinite(left) else '    ?'
        self.stream.write(
            f'\r[{"#" * filled}{"-" * (width - filled)}] {done}/{self.total} runs'
            f'  {rate:5.1f} runs/s  ETA {eta}'
        )
        if done == self.total:
            self.stream.write('\n')
        self.stream.flush()


# -- running -------------------------------------------------------------------------
def _worker(job):
    index, task, config = job
    return index, run_task(task, config)


def run_study(
    tasks,
    config: dict,
    store: StudyStore,
    backend,
    progress: Progress | None = None,
    in_flight: int = 64,
) -> None:
    """Run every task the store has not recorded yet, recording each as it finishes."""
    jobs = ((i, t, config) for i, t in enumerate(tasks) if not store.finished(i))
    for index, row in backend.map_unordered(_worker, jobs, in_flight):
        store.add(index, row)
        if progress is not None:
            progress(store.recorded)


def write_outputs(out: Path, summary, sheep, dogs, family, command, meta) -> None:
    """summary.json, tables.md, success_heatmap.png from a finished results.csv."""
    with open(out / 'summary.json', 'w') as fh:
        json.dump({**meta, **summary}, fh, indent=2)
    (out / 'tables.md').write_text(tables_markdown(summary, sheep, dogs, family, command) + '\n')
    from herding_ros.sim.plotting import plot_heatmaps

    panels = []
    for ctrl in variants(summary):
        for col in sorted({c['collision'] for c in summary['cells']}):
            grid = np.full((len(sheep), len(dogs)), np.nan)
            for c in summary['cells']:
                if variant(c) == ctrl and c['collision'] == col:
                    grid[sheep.index(c['n_sheep']), dogs.index(c['n_dogs'])] = c['success_rate']
            panels.append((f'{family}, {ctrl}, collision {"on" if col else "off"}', grid))
    plot_heatmaps(panels, sheep, dogs, out / 'success_heatmap.png')


# -- arguments -----------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'expected comma-separated integers, got {text!r}'
        ) from None
    if not values:
        raise argparse.ArgumentTypeError('the grid is empty')
    if any(v < 1 or v > MAX_AGENTS for v in values):
        raise argparse.ArgumentTypeError(f'counts must be 1..{MAX_AGENTS}, got {text!r}')
    return values


def _bounded_int(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f'must be {lo}..{hi}, got {value}')
        return value

    return parse


def _choices(what: str, allowed) -> callable:
    """A parser of comma-separated names from ``allowed`` (e.g. controller kinds)."""

    def parse(text: str) -> list[str]:
        values = [v.strip() for v in text.split(',') if v.strip()]
        bad = [v for v in values if v not in allowed]
        if not values or bad:
            raise argparse.ArgumentTypeError(
                f'unknown {what} {bad or text!r}; choose from '
                f'{", ".join(allowed)} (comma-separated)'
            )
        return values

    return parse


_controllers = _choices('controller', tuple(KINDS))
_models = _choices('model', MODELS)


def _model_error(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not 0.0 <= value <= MAX_MODEL_ERROR:
        raise argparse.ArgumentTypeError(f'must be in [0, {MAX_MODEL_ERROR}], got {text!r}')
    return value


def _cells_help(axis: int, noun: str) -> str:
    """``--sheep`` / ``--dogs`` help, from the families' default cells (one place)."""

    def counts(cells) -> str:
        return ','.join(map(str, cells[axis]))

    own = '; '.join(f'{family} {counts(cells)}' for family, cells in DEFAULT_CELLS.items())
    return f'{noun} counts (default: {counts(PAPER_CELLS)}; {own})'


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='herding_montecarlo', description=__doc__.split('\n')[0])
    p.add_argument('--sheep', type=_int_list, default=None, help=_cells_help(0, 'sheep'))
    p.add_argument('--dogs', type=_int_list, default=None, help=_cells_help(1, 'dog'))
    p.add_argument('--runs', type=_bounded_int(1, MAX_RUNS), default=100, help='runs per cell')
    p.add_argument('--collision', choices=['on', 'off', 'both'], default='both')
    p.add_argument(
        '--controller',
        type=_controllers,
        default=['paper'],
        help=f'{", ".join(KINDS)}; comma-separated to compare',
    )
    p.add_argument('--scenario', choices=FAMILIES, default='adversarial')
    p.add_argument(
        '--model-error',
        type=_model_error,
        default=None,
        metavar='F',
        help='true sheep parameters drawn around the nominal ones (study key '
        'model_error): gains within a factor 1 + F, R_S within +-F/2, goal '
        'within F x R_p',
    )
    p.add_argument(
        '--model',
        type=_models,
        default=None,
        help='what the controller knows of the sheep: known, nominal, adaptive '
        '(comma-separated; default: all three with --model-error, else known)',
    )
    p.add_argument(
        '--config',
        action='append',
        default=None,
        help='YAML overriding config/montecarlo.yaml (repeat: merged in order)',
    )
    p.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='one study key (dotted for nested: practical.nominal=guard); repeat',
    )
    _add_run_options(p)
    return p


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """How a study runs and what it does with an earlier one: seed, workers, backend,
    output, resume, render and replay."""
    p.add_argument('--seed', type=_bounded_int(0, MAX_SEED), default=0)
    p.add_argument('--workers', type=_bounded_int(1, MAX_WORKERS), default=1)
    p.add_argument(
        '--backend',
        choices=BACKENDS,
        default='local',
        help='local: this machine (process pool); ray: a Ray instance or cluster',
    )
    p.add_argument('--address', default=None, help='Ray cluster address (with --backend ray)')
    p.add_argument('--out', default='results')
    p.add_argument('--no-progress', action='store_true')
    p.add_argument(
        '--resume',
        metavar='DIR',
        default=None,
        help='finish the interrupted study in DIR (its own arguments are reused)',
    )
    p.add_argument(
        '--render',
        metavar='DIR',
        default=None,
        help='rebuild summary.json, tables.md and the heatmap from DIR/results.csv',
    )
    p.add_argument(
        '--replay',
        nargs=3,
        type=_bounded_int(0, MAX_SEED),
        metavar=('N_SHEEP', 'N_DOGS', 'SEED'),
        help='re-simulate one run (seed from results.csv) and draw it',
    )


def check_runnable(parser, args, config: dict, collisions) -> None:
    """Build every controller's scenario at the largest cell once: bad values exit 2 now."""
    for ctrl in args.controller:
        for model in args.model:
            for col in collisions:
                task = Task(
                    args.scenario, ctrl, max(args.sheep), max(args.dogs), col, 0, args.seed, model
                )
                try:
                    believed_and_true(task, config)
                except ValueError as exc:
                    parser.error(f'--controller {ctrl} --model {model}: {exc}')


def _stop_on_signals() -> dict:
    """Ctrl-C and SIGTERM interrupt the study (finished runs are on disk), even when the
    parent started it with SIGINT ignored.  Returns the handlers to restore afterwards."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in saved:
        signal.signal(sig, signal.default_int_handler)
    return saved


# -- what a study is -----------------------------------------------------------------
#: The options that decide a study's rows; --resume refuses any of them changed.
STUDY_OPTIONS = (
    'sheep',
    'dogs',
    'runs',
    'collision',
    'controller',
    'scenario',
    'model',
    'seed',
    'config',
    'set',
    'model_error',
)
#: The options that only say where and how fast the runs execute.
RUN_OPTIONS = ('workers', 'backend', 'address', 'no_progress')


def _resolve(parser, args) -> dict:
    """Fill the family's default grid and models into ``args``; return the config."""
    sheep, dogs = DEFAULT_CELLS.get(args.scenario, PAPER_CELLS)
    args.sheep = list(sheep) if args.sheep is None else args.sheep
    args.dogs = list(dogs) if args.dogs is None else args.dogs
    sets = list(args.set)
    if args.model_error is not None:
        sets.append(f'model_error={args.model_error!r}')
    try:
        config = load_config(args.config, sets, args.scenario)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        parser.error(f'--config/--set: {exc}')
    if args.model is None:
        args.model = list(MODELS) if config['model_error'] > 0 else ['known']
    return config


def _fingerprint(argv: list[str], args, config: dict) -> dict:
    """Everything that decides the study's rows, as stored in study.db."""
    options = {k: getattr(args, k) for k in STUDY_OPTIONS}
    return {'argv': argv, 'options': options, 'config': config, 'version': VERSION}


def _explicit(argv: list[str]) -> dict:
    """The options written on a command line (not their defaults)."""
    quiet = build_parser()
    for action in quiet._actions:
        action.default = argparse.SUPPRESS
    return vars(quiet.parse_args(argv))


def _first_difference(old, new, path: str = '') -> str | None:
    """The first key (dotted) where two configs differ, with both values, or None."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            found = _first_difference(old.get(key), new.get(key), f'{path}{key}.')
            if found:
                return found
        return None
    return None if old == new else f'{path[:-1]} was {old!r}, now {new!r}'


def _resume(parser, argv: list[str], folder: Path):
    """(args, config, store) of the stored study in ``folder``, with this command's run
    options; exit 2 when the folder holds no study, or the command or the
    config files now say something else than the study did."""
    flag = f'--resume {folder}'
    try:
        store = (
            StudyStore.open(folder)
            if StudyStore.has_study(folder)
            else _import_journal(parser, folder)
        )
    except StoreError as exc:
        parser.error(f'{flag}: {exc}')
    try:
        return _check_resume(parser, argv, folder, store)
    except SystemExit:
        store.close()
        raise


def _check_resume(parser, argv: list[str], folder: Path, store: StudyStore):
    flag = f'--resume {folder}'
    stored = store.fingerprint
    args = parser.parse_args(list(stored['argv']) + ['--out', str(folder)])
    args.resume = str(folder)
    given = _explicit(argv)
    for key in STUDY_OPTIONS:
        if key in given and given[key] != stored['options'].get(key):
            name = '--' + key.replace('_', '-')
            parser.error(
                f"{flag}: {name} {given[key]!r} differs from the study's "
                f'{stored["options"].get(key)!r} (a resumed study keeps its own '
                'options; start a new study in another --out to change them)'
            )
    for key in RUN_OPTIONS:
        if key in given:
            setattr(args, key, given[key])
    if stored.get('version') not in (None, VERSION):
        parser.error(
            f'{flag}: the study was made by herding_ros {stored["version"]}, this is '
            f'{VERSION}: its rows would mix two versions'
        )
    now = _resolve(parser, args)
    change = _first_difference(stored['config'], now)
    if change:
        parser.error(
            f'{flag}: the config files changed since the study began ({change}); '
            'restore them, or start a new study in another --out'
        )
    for key in STUDY_OPTIONS:
        setattr(args, key, stored['options'].get(key, getattr(args, key)))
    return args, stored['config'], store


def _import_journal(parser, folder: Path) -> StudyStore:
    """A study.db from an earlier version's CSV journal, when the folder has one."""
    try:
        saved = json.loads((folder / 'study.json').read_text())
        argv, config = list(saved['argv']), saved['config']
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise StoreError(f'no study to resume ({exc})') from None
    args = parser.parse_args(argv + ['--out', str(folder)])
    _resolve(parser, args)
    fingerprint = {**_fingerprint(argv, args, config), 'version': None}
    store, dropped = StudyStore.import_csv_journal(folder, fingerprint)
    print(
        f'herding_montecarlo: imported {store.recorded} runs from the CSV journal of an '
        f'earlier version into {folder / "study.db"}'
        + (f' ({dropped} damaged lines dropped; those runs are run again)' if dropped else ''),
        file=sys.stderr,
    )
    return store


def _new_study(parser, argv: list[str], args, config: dict, out: Path) -> StudyStore:
    """A fresh study.db in ``out``; an unfinished study there is refused, not replaced."""
    if StudyStore.has_study(out):
        try:
            old = StudyStore.open(out)
            unfinished = not old.complete
            old.close()
        except StoreError:
            unfinished = False
        if unfinished:
            parser.error(
                f'--out {out} holds an unfinished study: --resume {out} finishes it, '
                'or choose another --out'
            )
    elif (out / 'pending.csv').exists():
        parser.error(
            f'--out {out} holds an interrupted study of an earlier version: '
            f'--resume {out} finishes it, or choose another --out'
        )
    return StudyStore.create(out, _fingerprint(argv, args, config))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.render:
        return render(Path(args.render), argv)
    if args.resume:
        folder = Path(args.resume)
        if not folder.is_dir():
            parser.error(f'--resume {folder}: no such folder')
        lock = _lock(parser, folder, f'--resume {folder}')
    else:
        config = _resolve(parser, args)
        if args.replay:
            return replay(parser, args, config, _collisions(args), Path(args.out))
        check_runnable(parser, args, config, _collisions(args))
        out = Path(args.out)
        require_writable(parser, '--out', out)
        lock = _lock(parser, out, f'--out {out}')
    store = None
    try:  # the lock is released however this ends
        if args.resume:
            args, config, store = _resume(parser, argv, folder)
            argv = list(store.fingerprint['argv'])
        else:
            store = _new_study(parser, argv, args, config, out)
        return _run(parser, argv, args, config, store)
    finally:
        if store is not None:
            store.close()
        lock.release()


def _collisions(args) -> list[bool]:
    return {'on': [True], 'off': [False], 'both': [False, True]}[args.collision]


def _lock(parser, folder: Path, flag: str) -> FolderLock:
    try:
        return FolderLock(folder)
    except StoreError as exc:
        parser.error(f'{flag}: {exc}')
    except OSError as exc:
        parser.error(f'{flag}: cannot lock the folder ({exc.strerror or exc})')


def _run(parser, argv: list[str], args, config: dict, store: StudyStore) -> int:
    """Run what the store lacks, then export results.csv, summary, tables and heatmap."""
    out, collisions = store.folder, _collisions(args)
    command = 'herding_montecarlo ' + shlex.join(argv)
    try:
        backend = make_backend(args.backend, args.workers, args.address)
    except BackendError as exc:
        parser.error(str(exc))
    total, tasks = _grid(args, collisions)
    progress = None if args.no_progress else Progress(total, store.recorded)
    start = time.perf_counter()
    saved = _stop_on_signals() if threading.current_thread() is threading.main_thread() else {}
    stopped = None
    try:
        run_study(tasks, config, store, backend, progress, in_flight=16 * args.workers)
    except KeyboardInterrupt:
        stopped = ('\ninterrupted', 130)
    except WorkerDied as exc:
        stopped = (f'herding_montecarlo: {exc}', 1)
    except (sqlite3.Error, OSError) as exc:
        stopped = (f'herding_montecarlo: cannot record a run in {out} ({exc})', 1)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        backend.close()
    if stopped is not None:
        return _stopped(store, total, *stopped)
    store.mark_complete()
    _export(args, command, config, store, total, time.perf_counter() - start)
    return 0


def _grid(args, collisions: list[bool]) -> tuple[int, Iterator]:
    """How many runs the command's grid holds, and its tasks in order."""
    total = len(args.controller) * len(args.model) * len(collisions)
    total *= len(args.sheep) * len(args.dogs) * args.runs
    tasks = iter_tasks(
        args.sheep,
        args.dogs,
        args.runs,
        collisions,
        args.controller,
        args.scenario,
        args.seed,
        args.model,
    )
    return total, tasks


def _export(
    args, command: str, config: dict, store: StudyStore, total: int, elapsed: float
) -> None:
    """results.csv, summary, tables and heatmap of a complete study."""
    out = store.folder
    store.export_results()
    summary = summarise(store.rows())
    meta = {
        'command': command,
        'scenario': args.scenario,
        'seed': args.seed,
        'runs': args.runs,
        'workers': args.workers,
        'backend': args.backend,
        'resumed': bool(args.resume),
        'elapsed_s': elapsed,
        'runs_per_second': total / elapsed if elapsed > 0 else None,
        'config': config,
    }
    write_outputs(out, summary, args.sheep, args.dogs, args.scenario, command, meta)
    print(tables_markdown(summary, args.sheep, args.dogs, args.scenario, command))
    print(
        f'{total} runs in {elapsed:.1f} s with {args.workers} worker(s) ({args.backend}); '
        f'outputs in {out}/'
    )


def _stopped(store: StudyStore, total: int, why: str, code: int) -> int:
    """Export what is recorded and say how to finish the study."""
    out = store.folder
    try:
        store.export_results()
        exported = ''
    except OSError as exc:
        exported = f' (results.csv not exported: {exc.strerror or exc})'
    print(
        f'{why}: {store.recorded} of {total} runs saved in {out}/{exported}; finish with: '
        f'herding_montecarlo --resume {out}',
        file=sys.stderr,
    )
    return code


def render(folder: Path, argv) -> int:
    """Re-render a finished study's summary, tables and heatmap without simulating."""
    path = folder / 'results.csv'
    if not path.exists() or next(iter_rows(path), None) is None:
        raise SystemExit(f'{path} has no rows')
    meta_path = folder / 'summary.json'
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    meta.pop('cells', None)
    sheep, dogs, family = set(), set(), None
    for r in iter_rows(path):
        sheep.add(r['n_sheep'])
        dogs.add(r['n_dogs'])
        family = family or r['scenario']
    command = meta.get('command', 'herding_montecarlo ' + ' '.join(argv or []))
    summary = summarise(iter_rows(path))
    write_outputs(folder, summary, sorted(sheep), sorted(dogs), family, command, meta)
    print(tables_markdown(summary, sorted(sheep), sorted(dogs), family, command))
    return 0


def replay(parser, args, config, collisions, out: Path) -> int:
    """Re-simulate runs with the given seed, print their rows, draw their trajectories."""
    from herding_ros.sim.plotting import plot_trajectory

    n, m, seed = args.replay
    if n < 1 or m < 1 or n > MAX_AGENTS or m > MAX_AGENTS:
        parser.error(f'--replay N_SHEEP and N_DOGS must be 1..{MAX_AGENTS}, got {n} {m}')
    out.mkdir(parents=True, exist_ok=True)
    for ctrl in args.controller:
        for model in args.model:
            for col in collisions:
                task = Task(args.scenario, ctrl, n, m, col, -1, seed, model)
                try:
                    scenario, traj, policy = simulate_task(task, config)
                except ValueError as exc:
                    parser.error(f'--replay {n} {m} {seed}: {exc}')
                row = outcome_row(task, traj, policy)
                variant = ctrl if model == 'known' else f'{ctrl}-{model}'
                name = (
                    f'replay_{args.scenario}_{variant}_{"col" if col else "nocol"}_'
                    f'{n}v{m}_{seed}.png'
                )
                path = plot_trajectory(scenario, traj, out / name)
                print(json.dumps(row))
                print(f'trajectory: {path}')
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
