"""The Monte Carlo study on small grids: outputs, determinism, replay, bad arguments."""

import csv
import json

import pytest

from herding_ros.study.families import FAMILIES, random_scenario, run_seed
from herding_ros.study.config import load_config
from herding_ros.study.montecarlo import main
from herding_ros.study.results import COLUMNS


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp('mc')
    args = ['--sheep', '2,3', '--dogs', '2', '--runs', '3', '--collision', 'both',
            '--seed', '7', '--no-progress', '--controller', 'paper,parked']
    assert main(args + ['--workers', '1', '--out', str(out / 'serial')]) == 0
    assert main(args + ['--workers', '2', '--out', str(out / 'parallel')]) == 0
    return out


def test_outputs_columns_and_row_counts(study):
    rows = _rows(study / 'serial' / 'results.csv')
    assert len(rows) == 2 * 2 * 2 * 3                    # controllers x collision x cells x runs
    assert set(COLUMNS) <= set(rows[0])
    for key in ('n_sheep', 'n_dogs', 'collision', 'seed', 'success', 'collided'):
        assert all(r[key] != '' for r in rows)
    summary = json.loads((study / 'serial' / 'summary.json').read_text())
    assert len(summary['cells']) == 2 * 2 * 2 and summary['runs_per_second'] > 0
    tables = (study / 'serial' / 'tables.md').read_text()
    assert 'Table I' in tables and 'Table II' in tables and '(100)' in tables
    assert (study / 'serial' / 'success_heatmap.png').stat().st_size > 1000


def test_parallel_output_equals_serial(study):
    assert (study / 'serial' / 'results.csv').read_text() == \
        (study / 'parallel' / 'results.csv').read_text()


def test_replayed_run_reproduces_its_row(study, tmp_path, capsys):
    row = _rows(study / 'serial' / 'results.csv')[-1]
    col = 'on' if row['collision'] == 'True' else 'off'
    assert main(['--replay', row['n_sheep'], row['n_dogs'], row['seed'], '--collision', col,
                 '--controller', row['controller'], '--out', str(tmp_path)]) == 0
    replayed = json.loads(capsys.readouterr().out.splitlines()[0])
    for key in ('success', 'collided', 'qp_failures'):
        assert str(replayed[key]) == row[key]
    assert float(replayed['closest_dog_sheep']) == pytest.approx(float(row['closest_dog_sheep']))
    assert list(tmp_path.glob('replay_*.png'))


def test_paper_controller_defends_two_v_two_on_fixed_seeds(tmp_path):
    assert main(['--sheep', '2', '--dogs', '2', '--runs', '6', '--collision', 'off', '--seed',
                 '123', '--no-progress', '--out', str(tmp_path)]) == 0
    rows = _rows(tmp_path / 'results.csv')
    assert sum(r['success'] == 'True' for r in rows) >= 5


@pytest.mark.parametrize('argv', [
    ['--sheep', ''], ['--dogs', '0'], ['--runs', '-1'], ['--controller', 'magic'],
    ['--collision', 'maybe'], ['--workers', '0'], ['--scenario', 'moon'],
    ['--sheep', 'a,b']])
def test_bad_arguments_exit_2_with_message(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv + ['--no-progress'])
    assert exc.value.code == 2
    assert 'error' in capsys.readouterr().err


@pytest.mark.parametrize('family', FAMILIES)
def test_initial_conditions_follow_the_rules(family):
    cfg = load_config()
    for run in range(5):
        sc = random_scenario(family, 6, 4, run_seed(0, 6, 4, run), cfg)
        again = random_scenario(family, 6, 4, run_seed(0, 6, 4, run), cfg)
        assert sc.to_dict() == again.to_dict()
        for i in range(6):
            for j in range(i):
                assert ((sc.sheep[i] - sc.sheep[j]) ** 2).sum() ** 0.5 >= cfg['min_sheep_separation']
        for x, y, r in sc.zones:
            assert (((sc.sheep - (x, y)) ** 2).sum(axis=1) ** 0.5 > r).all()
            assert (((sc.dogs - (x, y)) ** 2).sum(axis=1) ** 0.5 > r).all()
    assert run_seed(0, 6, 4, 1) != run_seed(0, 6, 4, 2) != run_seed(1, 6, 4, 2)


def test_render_rebuilds_the_same_tables(study, tmp_path):
    import shutil
    folder = tmp_path / 'copy'
    shutil.copytree(study / 'serial', folder)
    before = (folder / 'tables.md').read_text()
    (folder / 'tables.md').unlink()
    assert main(['--render', str(folder)]) == 0
    assert (folder / 'tables.md').read_text() == before


def test_tables_count_cells_where_practical_beats_the_others():
    from herding_ros.study.results import summarise  # noqa: PLC0415
    from herding_ros.study.tables import tables_markdown  # noqa: PLC0415
    rows = []
    for ctrl, wins in (('paper', [1, 0]), ('parked', [1, 1]), ('practical', [1, 1])):
        for n, w in zip((2, 4), wins):
            rows.append({'controller': ctrl, 'collision': True, 'n_sheep': n, 'n_dogs': 2,
                         'success': bool(w), 'collided': False, 'closest_zone_margin': 0.1,
                         'qp_failures': 0, 'dog_distance': 1.0 + w})
    text = tables_markdown(summarise(rows), [2, 4], [2], 'transit', 'cmd')
    assert 'practical against paper: better in 1 cells, equal in 1, worse in 0.' in text
    assert 'practical against parked: better in 0 cells, equal in 2, worse in 0.' in text
    assert 'practical at or above 95 % in 2 of 2 cells.' in text
    assert 'paper 1.50 m' in text


def test_every_study_override_loads_and_practical_settings_reach_the_policy():
    from pathlib import Path                                             # noqa: PLC0415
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
