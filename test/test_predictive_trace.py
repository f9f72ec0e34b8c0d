"""tools/predictive_trace.py: reruns a study's runs with the predictive controller changed."""

import csv
import importlib.util
import json
from pathlib import Path

import pytest

from herding_ros.study.config import load_config
from herding_ros.study.families import run_seed
from herding_ros.study.results import COLUMNS
from herding_ros.study.tasks import Task, run_task

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    'predictive_trace', ROOT / 'tools' / 'predictive_trace.py'
)
trace = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(trace)


def test_a_variant_is_settings_and_flags_and_a_bad_part_is_named():
    assert trace.parse_variant('iterations=10+block_time=0.2+no-filter') == (
        {'iterations': 10, 'block_time': 0.2},
        {'no-filter'},
    )
    assert trace.parse_variant('') == ({}, set())
    with pytest.raises(ValueError, match="'warp'"):
        trace.parse_variant('rho=1e-5+warp')


def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys):
    (tmp_path / 'study.json').write_text(json.dumps({'config': {}}))
    bad = [
        ['--study', str(tmp_path / 'none')],
        ['--study', str(tmp_path), '--variant', 'x=warp'],
        ['--study', str(tmp_path), '--variant', 'no-name'],
        ['--study', str(tmp_path), '--variant', 'x=iterations=0'],
        ['--study', str(tmp_path), '--variant', 'x=warp=3'],
    ]
    for argv in bad:
        assert trace.main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(bad) and all(line.startswith('predictive_trace: ') for line in err)
    assert 'iterations' in err[3] and 'warp' in err[4]


def _study(tmp_path: Path, config: dict, row: dict) -> Path:
    (tmp_path / 'study.json').write_text(json.dumps({'argv': [], 'config': config}))
    with open(tmp_path / 'results.csv', 'w', newline='') as f:
        w = csv.DictWriter(f, COLUMNS, extrasaction='ignore')
        w.writeheader()
        w.writerow(row)
    with open(tmp_path / 'oracle.csv', 'w', newline='') as f:
        w = csv.DictWriter(f, ['n_sheep', 'n_dogs', 'seed', 'planned', 'defended'])
        w.writeheader()
        w.writerow(
            {
                'n_sheep': row['n_sheep'],
                'n_dogs': row['n_dogs'],
                'seed': row['seed'],
                'planned': True,
                'defended': True,
            }
        )
    return tmp_path


def test_the_unchanged_variant_reruns_the_study_row(tmp_path, capsys):
    config = load_config(['experiments/speed_limited.yaml'], [], 'transit')
    task = Task('transit', 'predictive', 2, 2, True, 2, run_seed(0, 2, 2, 2))
    row = run_task(task, config)
    assert not row['success']  # a lost run: the tool traces only those
    study = _study(tmp_path, config, row)
    assert [r['seed'] for r in trace.traced_runs(study)] == [str(task.seed)]
    assert trace.main(['--study', str(study), '--variant', 'as is=']) == 0
    cell = capsys.readouterr().out.strip().splitlines()[-1].split('|')[3]
    assert float(cell) == pytest.approx(row['closest_zone_margin'], abs=5e-4)
    assert trace.main(['--study', str(study), '--variant', 'as is=', '--seed', '1']) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 2  # header rows only
