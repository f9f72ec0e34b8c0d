"""The Monte Carlo study on small grids: outputs, determinism, replay, bad arguments."""

import csv
import json

import numpy as np
import pytest

from herding_ros.study.config import load_config
from herding_ros.study.families import FAMILIES, random_scenario, run_seed
from herding_ros.study.montecarlo import main
from herding_ros.study.results import COLUMNS


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp('mc')
    args = [
        '--sheep',
        '2,3',
        '--dogs',
        '2',
        '--runs',
        '3',
        '--collision',
        'both',
        '--seed',
        '7',
        '--no-progress',
        '--controller',
        'paper,parked',
    ]
    assert main(args + ['--workers', '1', '--out', str(out / 'serial')]) == 0
    assert main(args + ['--workers', '2', '--out', str(out / 'parallel')]) == 0
    return out


def test_outputs_columns_and_row_counts(study):
    rows = _rows(study / 'serial' / 'results.csv')
    assert len(rows) == 2 * 2 * 2 * 3  # controllers x collision x cells x runs
    assert set(COLUMNS) <= set(rows[0])
    for key in ('n_sheep', 'n_dogs', 'collision', 'seed', 'success', 'collided'):
        assert all(r[key] != '' for r in rows)
    summary = json.loads((study / 'serial' / 'summary.json').read_text())
    assert len(summary['cells']) == 2 * 2 * 2 and summary['runs_per_second'] > 0
    tables = (study / 'serial' / 'tables.md').read_text()
    assert 'Table I' in tables and 'Table II' in tables and '(100)' in tables
    assert (study / 'serial' / 'success_heatmap.png').stat().st_size > 1000


def test_parallel_output_equals_serial(study):
    assert (study / 'serial' / 'results.csv').read_text() == (
        study / 'parallel' / 'results.csv'
    ).read_text()


def test_replayed_run_reproduces_its_row(study, tmp_path, capsys):
    row = _rows(study / 'serial' / 'results.csv')[-1]
    col = 'on' if row['collision'] == 'True' else 'off'
    assert (
        main(
            [
                '--replay',
                row['n_sheep'],
                row['n_dogs'],
                row['seed'],
                '--collision',
                col,
                '--controller',
                row['controller'],
                '--out',
                str(tmp_path),
            ]
        )
        == 0
    )
    replayed = json.loads(capsys.readouterr().out.splitlines()[0])
    for key in ('success', 'collided', 'qp_failures'):
        assert str(replayed[key]) == row[key]
    assert float(replayed['closest_dog_sheep']) == pytest.approx(float(row['closest_dog_sheep']))
    assert list(tmp_path.glob('replay_*.png'))


def test_paper_controller_defends_two_v_two_on_fixed_seeds(tmp_path):
    assert (
        main(
            [
                '--sheep',
                '2',
                '--dogs',
                '2',
                '--runs',
                '6',
                '--collision',
                'off',
                '--seed',
                '123',
                '--no-progress',
                '--out',
                str(tmp_path),
            ]
        )
        == 0
    )
    rows = _rows(tmp_path / 'results.csv')
    assert sum(r['success'] == 'True' for r in rows) >= 5


@pytest.mark.parametrize(
    'argv',
    [
        ['--sheep', ''],
        ['--dogs', '0'],
        ['--runs', '-1'],
        ['--controller', 'magic'],
        ['--collision', 'maybe'],
        ['--workers', '0'],
        ['--scenario', 'moon'],
        ['--sheep', 'a,b'],
    ],
)
def test_bad_arguments_exit_2_with_message(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv + ['--no-progress'])
    assert exc.value.code == 2
    assert 'error' in capsys.readouterr().err


@pytest.mark.parametrize('family', [f for f in FAMILIES if f != 'recovery'])
def test_initial_conditions_follow_the_rules(family):
    cfg = load_config(family=family)
    for run in range(5):
        sc = random_scenario(family, 6, 4, run_seed(0, 6, 4, run), cfg)
        again = random_scenario(family, 6, 4, run_seed(0, 6, 4, run), cfg)
        assert sc.to_dict() == again.to_dict()
        for i in range(6):
            for j in range(i):
                assert ((sc.sheep[i] - sc.sheep[j]) ** 2).sum() ** 0.5 >= cfg[
                    'min_sheep_separation'
                ]
        for x, y, r in sc.zones:
            assert (((sc.sheep - (x, y)) ** 2).sum(axis=1) ** 0.5 > r).all()
            assert (((sc.dogs - (x, y)) ** 2).sum(axis=1) ** 0.5 > r).all()
        if family == 'arena':  # everything starts on the table
            xmin, xmax, ymin, ymax = sc.arena
            pts = np.r_[sc.sheep, sc.dogs, [list(z[:2]) for z in sc.zones]]
            assert (pts[:, 0] > xmin).all() and (pts[:, 0] < xmax).all()
            assert (pts[:, 1] > ymin).all() and (pts[:, 1] < ymax).all()
            assert sc.dog_mode == sc.sheep_mode == 'robot' and sc.mocap_noise > 0
            assert sc.dog_max_speed == pytest.approx(cfg['speed_ratio'] * cfg['sheep_max_speed'])
        else:
            assert sc.ideal  # the paper's agents, exactly
    assert run_seed(0, 6, 4, 1) != run_seed(0, 6, 4, 2) != run_seed(1, 6, 4, 2)


def test_recovery_layouts_start_inside_and_follow_their_rules():
    cfg = load_config(family='recovery')
    lo, hi = cfg['dog_distance']
    for run in range(20):
        sc = random_scenario('recovery', 2, 2, run_seed(0, 2, 2, run), cfg)
        assert (
            sc.to_dict() == random_scenario('recovery', 2, 2, run_seed(0, 2, 2, run), cfg).to_dict()
        )
        [(x, y, r)] = sc.zones
        depth = r - np.hypot(*(sc.sheep - (x, y)).T)
        assert (depth >= cfg['inside_margin'] - 1e-12).all()  # every sheep inside
        assert np.hypot(*(sc.sheep[0] - sc.sheep[1])) >= cfg['min_sheep_separation']
        away = np.hypot(*(sc.dogs - sc.sheep.mean(axis=0)).T)
        assert ((away >= lo) & (away <= hi)).all()
        assert (np.hypot(*(sc.dogs - (x, y)).T) > r).all()
        xmin, xmax, ymin, ymax = sc.arena
        assert (sc.dogs[:, 0] > xmin).all() and (sc.dogs[:, 0] < xmax).all()
        assert sc.dog_mode == sc.sheep_mode == 'robot' and sc.recovery_limit == 15.0
    with pytest.raises(ValueError, match='inside_margin'):
        random_scenario('recovery', 1, 1, 0, {**cfg, 'inside_margin': 0.5})


def test_render_rebuilds_the_same_tables(study, tmp_path):
    import shutil

    folder = tmp_path / 'copy'
    shutil.copytree(study / 'serial', folder)
    before = (folder / 'tables.md').read_text()
    (folder / 'tables.md').unlink()
    assert main(['--render', str(folder)]) == 0
    assert (folder / 'tables.md').read_text() == before


def test_tables_count_cells_where_practical_beats_the_others():
    from herding_ros.study.results import summarise
    from herding_ros.study.tables import tables_markdown

    rows = []
    for ctrl, wins in (('paper', [1, 0]), ('parked', [1, 1]), ('practical', [1, 1])):
        for n, w in zip((2, 4), wins):
            rows.append(
                {
                    'controller': ctrl,
                    'collision': True,
                    'n_sheep': n,
                    'n_dogs': 2,
                    'success': bool(w),
                    'collided': False,
                    'closest_zone_margin': 0.1,
                    'qp_failures': 0,
                    'dog_distance': 1.0 + w,
                }
            )
    text = tables_markdown(summarise(rows), [2, 4], [2], 'transit', 'cmd')
    assert (
        'practical against paper: better in 1 cells, equal in 1, worse in 0; within 2 points in 1.'
    ) in text
    assert (
        'practical against parked: better in 0 cells, equal in 2, worse in 0; within 2 points in 2.'
    ) in text
    assert 'practical at or above 95 % in 2 of 2 cells.' in text
    assert 'paper 1.50 m' in text


def test_every_study_override_loads_and_practical_settings_reach_the_policy():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / 'experiments'
    paths = sorted(root.glob('practical_*.yaml'))
    assert len(paths) >= 5
    for path in paths:
        cfg = load_config([root / 'speed_limited.yaml', path])
        assert cfg['practical'], path
        sc = random_scenario('two-zones', 2, 2, 1, cfg, controller='practical')
        policy = sc.policy()
        for key, value in (cfg.get('practical') or {}).items():
            assert getattr(policy.settings, key) == value
    cfg = load_config([root / 'speed_limited.yaml', root / 'practical_squared_collision.yaml'])
    policy = random_scenario('transit', 2, 2, 1, cfg, controller='practical').policy()
    assert policy.controller.collision_barrier.form == 'squared'


def test_bad_practical_settings_are_named():
    cfg = load_config()
    cfg['practical'] = {'nominal': 'guard', 'standof': 0.3}
    with pytest.raises(ValueError, match='standof'):
        random_scenario('transit', 2, 2, 1, cfg, controller='practical')
    cfg['practical'] = {'nominal': 'circle'}
    with pytest.raises(ValueError, match='nominal'):
        random_scenario('transit', 2, 2, 1, cfg, controller='practical')


# -- a study that survives faults ------------------------------------------------------
SMALL = [
    '--sheep',
    '2',
    '--dogs',
    '2,3',
    '--runs',
    '3',
    '--collision',
    'on',
    '--seed',
    '5',
    '--controller',
    'paper,parked',
    '--no-progress',
]


@pytest.mark.parametrize(
    'argv, named',
    [
        (['--set', 'gamma=-1'], 'gamma'),
        (['--set', 'zone_radius=0'], 'zone_radius'),
        (['--set', 'practical.nominal=bogus'], 'nominal'),
        (['--set', 'bogus=1'], 'bogus'),
        (['--set', 'dog_area=[1, 0, 0, 1]'], 'dog_area'),
        (['--set', 'arena=[1, 0, 0, 1]'], 'arena'),
        (['--set', 'duration=abc'], 'duration'),
        (['--sheep', '100000'], '--sheep'),
        (['--runs', '1000000000'], '--runs'),
        (['--seed', '-1'], '--seed'),
        (['--workers', '0'], '--workers'),
        (['--replay', '0', '0', '0'], '--replay'),
        (['--controller', 'practical'], 'dog_max_speed'),
        (['--backend', 'local', '--address', 'x:1'], '--address'),
    ],
)
def test_bad_studies_exit_2_naming_the_value_before_any_run(argv, named, tmp_path, capsys):
    out = tmp_path / 'out'
    with pytest.raises(SystemExit) as exc:
        main(SMALL + argv + ['--out', str(out)])
    assert exc.value.code == 2
    assert named in capsys.readouterr().err
    assert not (out / 'results.csv').exists()  # refused before the first run


def test_unwritable_out_is_refused_first(tmp_path, capsys):
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    with pytest.raises(SystemExit) as exc:
        main(SMALL + ['--out', str(blocker / 'sub')])
    assert exc.value.code == 2 and '--out' in capsys.readouterr().err


def test_set_and_config_merge_nested_keys(tmp_path):
    extra = tmp_path / 'x.yaml'
    extra.write_text('practical: {nominal: guard}\ndog_max_speed: 2.0\n')
    cfg = load_config([extra], ['practical.slack_penalty=10', 'gamma=4'])
    assert cfg['practical'] == {'nominal': 'guard', 'slack_penalty': 10}
    assert cfg['gamma'] == 4 and cfg['dog_max_speed'] == 2.0
    sc = random_scenario('transit', 2, 2, 1, cfg, controller='practical')
    assert sc.settings.nominal == 'guard' and sc.settings.slack_penalty == 10


def _interrupt_after(monkeypatch, count):
    """Make the store raise KeyboardInterrupt (as Ctrl-C would) after ``count`` rows."""
    from herding_ros.study.store import StudyStore

    original, seen = StudyStore.add, []

    def add(self, index, row):
        original(self, index, row)
        seen.append(index)
        if len(seen) == count:
            raise KeyboardInterrupt

    monkeypatch.setattr(StudyStore, 'add', add)


@pytest.mark.parametrize('workers', ['1', '2'])
def test_interrupted_study_keeps_its_runs_and_resume_gives_the_same_csv(
    workers, tmp_path, monkeypatch, capsys
):
    whole, part = tmp_path / 'whole', tmp_path / 'part'
    assert main(SMALL + ['--workers', workers, '--out', str(whole)]) == 0
    with monkeypatch.context() as m:
        _interrupt_after(m, 5)
        assert main(SMALL + ['--workers', workers, '--out', str(part)]) == 130
    assert 'resume' in capsys.readouterr().err
    assert len(_rows(part / 'results.csv')) == 5  # every finished run is on disk
    with pytest.raises(SystemExit):  # no silent overwrite
        main(SMALL + ['--out', str(part)])
    assert main(['--resume', str(part)]) == 0
    assert (part / 'results.csv').read_text() == (whole / 'results.csv').read_text()
    assert json.loads((part / 'summary.json').read_text())['resumed'] is True


def test_tasks_are_streamed_not_listed():
    from herding_ros.study.tasks import iter_tasks

    tasks = iter_tasks([2], [2], 10**9, [True], ['paper'], 'adversarial', 0)
    first = [next(tasks) for _ in range(3)]  # instant: nothing is built ahead
    assert [t.run for t in first] == [0, 1, 2]


@pytest.mark.slow
def test_ray_backend_gives_the_local_csv(study, tmp_path):
    args = [
        '--sheep',
        '2,3',
        '--dogs',
        '2',
        '--runs',
        '3',
        '--collision',
        'both',
        '--seed',
        '7',
        '--no-progress',
        '--controller',
        'paper,parked',
    ]
    assert main(args + ['--backend', 'ray', '--workers', '2', '--out', str(tmp_path)]) == 0
    assert (tmp_path / 'results.csv').read_text() == (study / 'serial' / 'results.csv').read_text()


@pytest.mark.slow
def test_ctrl_c_on_a_running_study_keeps_runs_and_exits_130(tmp_path):
    """A real SIGINT to the study's process group (as a terminal sends it), then --resume.

    The study is started with SIGINT ignored, as a script's background job inherits it:
    it must still stop and keep its runs.
    """
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from herding_ros.study.store import recorded_runs

    args = [
        '--sheep',
        '2,4,6',
        '--dogs',
        '2',
        '--runs',
        '500',
        '--collision',
        'on',
        '--controller',
        'parked',
        '--no-progress',
        '--workers',
        '2',
        '--set',
        'duration=2',
    ]
    out = tmp_path / 'cut'
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        [sys.executable, '-m', 'herding_ros.study.montecarlo', *args, '--out', str(out)],
        cwd=root,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    deadline = time.monotonic() + 300  # generous: only a bound on a hang
    while time.monotonic() < deadline and proc.poll() is None:
        if recorded_runs(out) >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, 'the study ended before it could be interrupted'
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert 'herding_montecarlo --resume' in err
    kept = len(_rows(out / 'results.csv'))  # exported at the interruption
    assert kept == recorded_runs(out)
    assert 3 <= kept < 1500
    assert main(['--resume', str(out)]) == 0
    whole = tmp_path / 'whole'
    assert main(args + ['--out', str(whole)]) == 0
    assert (out / 'results.csv').read_text() == (whole / 'results.csv').read_text()


def test_a_study_leaves_the_callers_signal_handlers_as_they_were(tmp_path):
    """An in-process study must not leave its Ctrl-C handlers behind: pool workers forked
    later would inherit them and survive the pool's SIGTERM (a hang at terminate)."""
    import signal

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(SMALL + ['--workers', '2', '--out', str(tmp_path)]) == 0
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_dead_worker_is_an_error_not_a_hang():
    """A worker that dies (here os._exit, in the field a crash in native code) loses its
    job; the pool would wait for it forever, the backend raises instead."""
    import os

    from herding_ros.study.backends import LocalBackend, WorkerDied

    with pytest.raises(WorkerDied, match='died'):
        list(LocalBackend(2).map_unordered(os._exit, [3, 3], 4))
