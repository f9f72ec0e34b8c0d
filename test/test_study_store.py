"""The study folder: a database no kill, crash or full disk can corrupt, a fingerprint that
--resume holds the command and the config files to, a lock, and rows that do not depend on
which worker ran them."""

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from herding_ros.study.montecarlo import main
from herding_ros.study.store import FolderLock, StoreError, StudyStore, recorded_runs

SMALL = [
    '--sheep',
    '2',
    '--dogs',
    '2,3',
    '--runs',
    '4',
    '--collision',
    'on',
    '--seed',
    '5',
    '--controller',
    'paper,parked',
    '--no-progress',
]


@pytest.fixture(scope='module')
def whole(tmp_path_factory) -> Path:
    """The uninterrupted study every interrupted one must reproduce byte for byte."""
    out = tmp_path_factory.mktemp('whole')
    assert main(SMALL + ['--out', str(out)]) == 0
    return out


def _interrupt_after(monkeypatch, count: int, error: BaseException) -> None:
    """Make the store raise ``error`` when recording run number ``count + 1``."""
    original, seen = StudyStore.add, []

    def add(self, index, row):
        if len(seen) == count:
            raise error
        seen.append(index)
        original(self, index, row)

    monkeypatch.setattr(StudyStore, 'add', add)


def test_a_full_disk_loses_no_run_and_resume_completes_the_same_csv(
    whole, tmp_path, monkeypatch, capsys
):
    part = tmp_path / 'part'
    with monkeypatch.context() as m:
        _interrupt_after(m, 6, sqlite3.OperationalError('database or disk is full'))
        assert main(SMALL + ['--out', str(part)]) == 1
    err = capsys.readouterr().err
    assert 'disk is full' in err and f'--resume {part}' in err and 'Traceback' not in err
    assert StudyStore.open(part).recorded == 6
    assert main(['--resume', str(part)]) == 0
    assert (part / 'results.csv').read_bytes() == (whole / 'results.csv').read_bytes()


def test_a_transaction_is_all_or_nothing(tmp_path):
    store = StudyStore.create(tmp_path, {'argv': [], 'options': {}, 'config': {}})
    store.add(0, {'scenario': 'adversarial', 'run': 0})
    with pytest.raises(sqlite3.IntegrityError):  # one row per run, never two
        store.add(0, {'scenario': 'adversarial', 'run': 0})
    store.close()
    again = StudyStore.open(tmp_path)
    assert again.recorded == 1 and [r['run'] for r in again.rows()] == [0]


@pytest.mark.slow
def test_kill_9_at_random_moments_then_resume_gives_the_same_csv(whole, tmp_path):
    """SIGKILL mid-study (no handler runs), three times, then --resume: no partial, lost or
    duplicate run.  The kill waits on the database (rows recorded), not on a clock."""
    part = tmp_path / 'part'
    cmd = [sys.executable, '-m', 'herding_ros.study.montecarlo', *SMALL, '--out', str(part)]
    for target in (2, 5, 9):
        first = not (part / 'study.db').exists()
        proc = subprocess.Popen(
            cmd if first else [*cmd[:3], '--resume', str(part)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while proc.poll() is None and recorded_runs(part) < target:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert subprocess.run([*cmd[:3], '--resume', str(part)], capture_output=True).returncode == 0
    assert (part / 'results.csv').read_bytes() == (whole / 'results.csv').read_bytes()
    runs = [
        (r['controller'], r['n_dogs'], r['run']) for r in csv.DictReader(open(part / 'results.csv'))
    ]
    assert len(runs) == len(set(runs)) == 16


def test_resume_refuses_a_changed_flag_by_name(whole, tmp_path, monkeypatch, capsys):
    part = tmp_path / 'part'
    with monkeypatch.context() as m:
        _interrupt_after(m, 3, KeyboardInterrupt())
        assert main(SMALL + ['--out', str(part)]) == 130
    capsys.readouterr()
    for flag, value in (('--seed', '9'), ('--runs', '5'), ('--controller', 'paper')):
        with pytest.raises(SystemExit) as exc:
            main(['--resume', str(part), flag, value])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and flag in err and value in err
    assert main(['--resume', str(part), '--workers', '2', '--seed', '5']) == 0  # same value
    assert (part / 'results.csv').read_bytes() == (whole / 'results.csv').read_bytes()


def test_resume_refuses_an_edited_config_file_naming_the_key(tmp_path, monkeypatch, capsys):
    cfg, part = tmp_path / 'extra.yaml', tmp_path / 'part'
    cfg.write_text('gamma: 4.0\n')
    with monkeypatch.context() as m:
        _interrupt_after(m, 2, KeyboardInterrupt())
        assert main(SMALL + ['--config', str(cfg), '--out', str(part)]) == 130
    capsys.readouterr()
    cfg.write_text('gamma: 6.0\n')
    with pytest.raises(SystemExit) as exc:
        main(['--resume', str(part)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and 'gamma was 4.0, now 6.0' in err
    cfg.write_text('gamma: 4.0\n')
    assert main(['--resume', str(part)]) == 0
    assert json.loads((part / 'study.json').read_text())['config']['gamma'] == 4.0


def test_a_held_folder_is_refused_naming_the_holder(tmp_path, capsys):
    folder = tmp_path / 'study'
    folder.mkdir()
    lock = FolderLock(folder)
    try:
        with pytest.raises(StoreError, match=str(os.getpid())):
            FolderLock(folder)
        for argv in (SMALL + ['--out', str(folder)], ['--resume', str(folder)]):
            with pytest.raises(SystemExit) as exc:
                main(argv)
            assert exc.value.code == 2
            assert f'pid {os.getpid()}' in capsys.readouterr().err
    finally:
        lock.release()
    assert main(SMALL + ['--out', str(folder)]) == 0  # free again


def test_a_new_study_does_not_overwrite_an_unfinished_one(tmp_path, monkeypatch, capsys):
    part = tmp_path / 'part'
    with monkeypatch.context() as m:
        _interrupt_after(m, 1, KeyboardInterrupt())
        assert main(SMALL + ['--out', str(part)]) == 130
    with pytest.raises(SystemExit) as exc:
        main(SMALL + ['--out', str(part)])
    assert exc.value.code == 2 and 'unfinished study' in capsys.readouterr().err


def _legacy_folder(whole: Path, folder: Path, damage: str) -> None:
    """The earlier version's CSV journal of ``whole`` after a crash: 7 rows in results.csv,
    then ``damage``; two later runs waiting in pending.csv (one of them cut short)."""
    folder.mkdir()
    lines = (whole / 'results.csv').read_text().splitlines(keepends=True)
    fingerprint = json.loads((whole / 'study.json').read_text())
    (folder / 'study.json').write_text(
        json.dumps({'argv': fingerprint['argv'], 'config': fingerprint['config']})
    )
    (folder / 'results.csv').write_text(''.join(lines[:8]) + damage)
    header = 'index,' + lines[0]
    (folder / 'pending.csv').write_text(header + '10,' + lines[11] + '12,' + lines[13][:30])


@pytest.mark.parametrize(
    'damage',
    [
        '',
        'adversarial,paper,known,2,2,Tr',
        'adversarial,paper,known,2,2,True,4,1,2.3adversarial,x\n',
    ],
)
def test_a_csv_journal_of_the_earlier_version_is_imported_and_resumed(
    whole, tmp_path, damage, capsys
):
    folder = tmp_path / 'legacy'
    _legacy_folder(whole, folder, damage)
    assert main(['--resume', str(folder)]) == 0
    assert 'imported 8 runs' in capsys.readouterr().err
    assert (folder / 'results.csv').read_bytes() == (whole / 'results.csv').read_bytes()
    assert not (folder / 'pending.csv').exists()


def test_a_folder_without_a_study_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / 'study.db').write_bytes(b'not a database at all' * 100)
    for argv in (['--resume', str(tmp_path)], ['--resume', str(tmp_path / 'nothing')]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err.strip()
        assert exc.value.code == 2 and len(err.splitlines()) == 1 and '--resume' in err


PRACTICAL = [
    '--scenario',
    'transit',
    '--sheep',
    '2',
    '--dogs',
    '1,2',
    '--runs',
    '3',
    '--collision',
    'on',
    '--seed',
    '3',
    '--no-progress',
    '--set',
    'duration=4',
    '--set',
    'dog_max_speed=1.0',
]


@pytest.mark.slow
@pytest.mark.parametrize('kind', ['practical', 'predictive'])
def test_rows_do_not_depend_on_the_workers(kind, tmp_path):
    """Serial, two workers (another run order per process) and a resume after a kill:
    byte-identical results.csv for the kinds whose solvers keep warm starts."""
    argv = PRACTICAL + ['--controller', kind]
    assert main(argv + ['--out', str(tmp_path / 'w1')]) == 0
    assert main(argv + ['--workers', '2', '--out', str(tmp_path / 'w2')]) == 0
    one = (tmp_path / 'w1' / 'results.csv').read_bytes()
    assert (tmp_path / 'w2' / 'results.csv').read_bytes() == one
    # The same runs in reverse order in one process: what ran before must not matter.
    from herding_ros.study.config import load_config
    from herding_ros.study.tasks import iter_tasks, run_task

    config = load_config(None, ['duration=4', 'dog_max_speed=1.0'], 'transit')
    tasks = list(iter_tasks([2], [1, 2], 3, [True], [kind], 'transit', 3))
    backwards = [run_task(t, config) for t in reversed(tasks)][::-1]
    rows = list(csv.DictReader(open(tmp_path / 'w1' / 'results.csv')))
    assert [r['dog_distance'] for r in rows] == [repr(b['dog_distance']) for b in backwards]


def _busy() -> None:
    while True:
        pass


@pytest.mark.slow
def test_a_predictive_study_beside_a_busy_cpu_gives_the_same_rows(tmp_path):
    """Simulated loops bound the planner by iterations, never by the wall clock: two busy
    processes on this machine's cores change nothing in results.csv."""
    import multiprocessing

    argv = PRACTICAL + ['--controller', 'predictive']
    assert main(argv + ['--out', str(tmp_path / 'alone')]) == 0
    hogs = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(2)]
    for h in hogs:
        h.start()
    try:
        assert main(argv + ['--out', str(tmp_path / 'busy')]) == 0
    finally:
        for h in hogs:
            h.terminate()
    alone = (tmp_path / 'alone' / 'results.csv').read_bytes()
    assert (tmp_path / 'busy' / 'results.csv').read_bytes() == alone


HOSTILE = [
    ('substeps', '1e9'),
    ('substeps', '0'),
    ('substeps', '2.5'),
    ('duration', '1e300'),
    ('duration', '-1'),
    ('duration', '.nan'),
    ('duration', '"20"'),
    ('control_rate', '1e-9'),
    ('control_rate', '"1e9"'),
    ('control_rate', '1e9'),
    ('control_rate', 'true'),
    ('duration', '100000'),
    ('k_g', '-1'),
    ('k_d', '1e9'),
    ('r_s', '0'),
    ('gamma', '.inf'),
    ('dog_max_speed', '-0.3'),
    ('dog_max_speed', '1e5'),
    ('sheep_max_speed', '"fast"'),
    ('mocap_drop', '1.5'),
    ('mocap_noise', '-0.1'),
    ('mocap_latency', '1e6'),
    ('cmd_drop', '-1'),
    ('robot_radius', '2'),
    ('wheel_base', '0'),
    ('offset_distance', '5'),
    ('wall_margin', '-1'),
    ('adaptive_window', '1e9'),
    ('seed', '-3'),
    ('collision_margin', '7'),
    ('practical.gain', '-4'),
    ('practical.standoff', '-1'),
    ('practical.lookahead', '-3'),
    ('practical.nominal', 'sideways'),
    ('predictive.rho', '-1'),
    ('predictive.blocks', '2.5'),
    ('predictive.intercept', '1'),
]


@pytest.mark.parametrize('key, value', HOSTILE)
def test_a_hostile_config_value_is_refused_by_name_before_any_run(key, value, tmp_path, capsys):
    out = tmp_path / 'out'
    with pytest.raises(SystemExit) as exc:
        main(SMALL + ['--set', f'{key}={value}', '--out', str(out)])
    err = capsys.readouterr().err.strip()
    named = key.replace('.', ' ')  # practical.gain is named 'practical gain'
    assert exc.value.code == 2 and len(err.splitlines()) == 1 and named in err, err
    assert not (out / 'study.db').exists()


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (Linux /proc)."""
    parent = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as fh:
                    parent[int(entry)] = int(fh.read().rsplit(')', 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    found, grew = {pid}, True
    while grew:
        more = {p for p, pp in parent.items() if pp in found} - found
        found |= more
        grew = bool(more)
    return found - {pid}


def _cmdline(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as fh:
            return fh.read().replace(b'\0', b' ').decode()[:120]
    except OSError:
        return '?'


def _alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


@pytest.mark.slow
def test_ray_processes_die_with_a_killed_driver(tmp_path):
    out = tmp_path / 'ray'
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'herding_ros.study.montecarlo',
            *SMALL,
            '--runs',
            '200',
            '--backend',
            'ray',
            '--workers',
            '1',
            '--out',
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    while proc.poll() is None and recorded_runs(out) < 2:  # Ray and a worker are running
        time.sleep(0.05)
    ray_processes = _descendants(proc.pid)
    assert ray_processes and proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 20.0  # a bound, not a measurement
    while any(_alive(p) for p in ray_processes) and time.monotonic() < deadline:
        time.sleep(0.1)
    survivors = {p: _cmdline(p) for p in ray_processes if _alive(p)}
    assert not survivors
