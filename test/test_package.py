"""The ament_python package: colcon builds it so that `ros2 run` finds every executable."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from herding_ros.sim.scenario import default_arena, load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = [
    'dog_controller',
    'sheep_simulator',
    'mock_vicon',
    'sheep_estimator',
    'herding_sim',
    'herding_montecarlo',
    'herding_oracle',
]


@pytest.mark.slow
def test_colcon_build_installs_executables_and_config(tmp_path):
    colcon = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
    if not Path(colcon).exists():
        pytest.fail('colcon is not installed (pip install colcon-core colcon-ros)')
    src = tmp_path / 'src' / 'herding_ros'
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            '.venv', '.git', 'build', 'install', 'log', 'results', '__pycache__', '*.egg-info'
        ),
    )
    proc = subprocess.run(
        [colcon, 'build', '--base-paths', 'src'],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    prefix = tmp_path / 'install' / 'herding_ros'
    # What `ros2 run herding_ros X` looks up: the ament index marker and lib/<pkg>/<X>.
    assert (prefix / 'share/ament_index/resource_index/packages/herding_ros').exists()
    for exe in EXECUTABLES:
        path = prefix / 'lib' / 'herding_ros' / exe
        assert path.exists() and os.access(path, os.X_OK), exe
    for cfg in ROOT.glob('config/*.yaml'):
        assert (prefix / 'share/herding_ros/config' / cfg.name).exists(), cfg.name
    for launch in ROOT.glob('launch/*.launch.yaml'):
        assert (prefix / 'share/herding_ros/launch' / launch.name).exists(), launch.name
    assert (prefix / 'share/herding_ros/package.xml').exists()
    # The installed entry points resolve to the installed modules (not to this checkout).
    site = next(prefix.glob('lib/python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site))
    for exe in ('herding_montecarlo', 'herding_oracle', 'herding_sim'):
        run = subprocess.run(
            [sys.executable, str(prefix / 'lib' / 'herding_ros' / exe), '--help'],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert run.returncode == 0 and 'usage' in run.stdout, exe + run.stderr[-2000:]
    assert (site / 'herding_ros' / 'sim' / 'default_arena.yaml').exists()


def test_package_xml_is_format_3_ament_python():
    text = (ROOT / 'package.xml').read_text()
    assert '<package format="3">' in text and '<build_type>ament_python</build_type>' in text
    for dep in ('rclpy', 'geometry_msgs', 'visualization_msgs', 'diagnostic_msgs'):
        assert f'<exec_depend>{dep}</exec_depend>' in text
    assert 'email="' in text and '@' in text.split('email="')[1].split('"')[0]


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    text = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/herding_ros' in text
    assert 'install_scripts=$base/lib/herding_ros' in text


def test_every_config_scenario_loads_and_arena_is_the_embedded_default():
    names = []
    for path in sorted(ROOT.glob('config/*.yaml')):
        if path.name.startswith('montecarlo'):  # study geometry, not a scenario
            continue
        if '/**' in (yaml.safe_load(path.read_text()) or {}):  # a node's params file
            continue
        names.append(load_scenario(path).name)
    assert {'arena', 'fig4_1v1', 'fig5_1v2', 'fig6_1v2_two_zones', 'pen'} <= set(names)
    arena = load_scenario(ROOT / 'config/arena.yaml')
    assert arena.to_dict() == default_arena().to_dict()
    assert len(arena.dogs) == 2 and len(arena.sheep) == 3 and len(arena.zones) == 1


@pytest.mark.parametrize(
    'change,match',
    [
        ({'zones': [[0, 0, -1]]}, 'radii'),
        ({'sheep': [[0, 0, 0]]}, 'shape'),
        ({'controller': 'nope'}, 'controller'),
        ({'duration': 0}, 'duration'),
        ({'bogus': 1}, 'unknown'),
        ({'name': '../../x'}, 'name'),
        ({'name': 'a/b'}, 'name'),
        ({'collision': 'yes'}, 'collision'),
    ],
)
def test_bad_scenarios_are_rejected(tmp_path, change, match):
    data = yaml.safe_load((ROOT / 'config/arena.yaml').read_text())
    data.update(change)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises((ValueError, TypeError), match=match):
        load_scenario(path)


@pytest.mark.slow
@pytest.mark.parametrize(
    'script, args',
    [
        ('tick_time.py', ['--sizes', '2x2', '--ticks', '30']),
        ('soft_rows_worst_case.py', ['--rows', '120']),
        ('node_scale.py', ['--sheep', '6', '--dogs', '3', '--seconds', '1']),
    ],
)
def test_benchmarks_run(script, args):
    """The benchmark scripts still run against the current API (they print figures)."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'benchmarks' / script), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ' us' in proc.stdout or ' ms' in proc.stdout


@pytest.mark.slow
def test_estimator_benchmark_and_accuracy_tool_run():
    for script, args in (
        ('benchmarks/estimator_update.py', ['--frames', '200']),
        ('tools/estimation_accuracy.py', ['--runs', '2', '--seconds', '1']),
    ):
        proc = subprocess.run(
            [sys.executable, str(ROOT / script), *args],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=ROOT,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
