"""A node's command line before anything starts: --help, params files meant for others."""

import pytest

from herding_ros.nodes import dog_controller, mock_vicon, sheep_simulator
from herding_ros.nodes.dog_controller import speed_cap_mismatch
from herding_ros.nodes.runner import check_params_files


@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_help_lists_the_parameters_and_starts_nothing(flag, capsys, monkeypatch):
    import rclpy

    monkeypatch.setattr(rclpy, 'init', lambda *a, **k: pytest.fail('rclpy.init called'))
    assert dog_controller.main([flag]) == 0
    out = capsys.readouterr().out
    for name in ('dog_max_speed', 'dog_separation', 'robot_radius', 'controller', 'zones'):
        assert f'  {name} (default' in out
    assert mock_vicon.main([flag]) == 0 and sheep_simulator.main([flag]) == 0


@pytest.mark.parametrize(
    'section, ok',
    [
        ('dog_controler', False),
        ('/arena1/dog_controler', False),
        ('dog_controller', True),
        ('/dog_controller', True),
        ('/arena1/dog_controller', True),
        ('/**', True),
        ('/*/dog_controller', True),
    ],
)
def test_a_params_file_without_a_section_for_the_node_exits_2(
    section, ok, tmp_path, capsys, monkeypatch
):
    path = tmp_path / 'p.yaml'
    path.write_text(f'{section}:\n  ros__parameters:\n    control_rate: 20.0\n')
    if ok:
        assert (
            check_params_files(['--ros-args', '--params-file', str(path)], 'dog_controller') is None
        )
        return
    assert dog_controller.main(['--ros-args', '--params-file', str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'no section for this node' in err and section in err


def test_a_remapped_node_name_is_the_section_it_needs(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('herder:\n  ros__parameters:\n    control_rate: 20.0\n')
    argv = ['--ros-args', '-r', '__node:=herder', '--params-file', str(path)]
    assert check_params_files(argv, 'dog_controller') is None


def test_a_robot_limit_below_the_controllers_cap_is_warned():
    assert speed_cap_mismatch(0.3, 0.3) is None and speed_cap_mismatch(0.5, None) is None
    assert 'below dog_max_speed' in speed_cap_mismatch(0.2, 0.3)
