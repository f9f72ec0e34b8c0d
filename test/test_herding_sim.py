"""herding_sim as a tool: flags, isolation, true-state metrics, --check."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rosgraph_msgs.msg import Clock

from herding_ros.nodes import herding_sim
from herding_ros.nodes.herding_sim import (
    build_parser,
    main,
    node_parameters,
    run_arena,
    scenario_from_args,
)
from herding_ros.sim.scenario import default_arena

ROOT = Path(__file__).resolve().parents[1]


def _scenario(argv):
    parser = build_parser()
    return scenario_from_args(parser, parser.parse_args(argv))


def test_flags_override_the_scenario_key_of_the_same_name():
    sc = _scenario(
        [
            '--controller',
            'paper',
            '--sheep-mode',
            'virtual',
            '--dog-max-speed',
            '0.4',
            '--sheep-max-speed',
            'none',
            '--mocap-noise',
            '0.003',
            '--mocap-latency',
            '0.07',
            '--mocap-drop',
            '0.2',
            '--seed',
            '9',
            '--control-rate',
            '25',
            '--collision-margin',
            '0.02',
            '--set',
            'wheel_max_speed=0.8',
        ]
    )
    assert (sc.controller, sc.sheep_mode, sc.dog_max_speed, sc.sheep_max_speed) == (
        'paper',
        'virtual',
        0.4,
        None,
    )
    assert (sc.mocap_noise, sc.mocap_latency, sc.mocap_drop, sc.seed) == (0.003, 0.07, 0.2, 9)
    assert sc.control_rate == 25.0 and sc.wheel_max_speed == 0.8
    params = node_parameters(sc)
    assert (
        params['mock_vicon']['mocap_noise'] == 0.003
        and params['mock_vicon']['mocap_latency'] == 0.07
    )
    assert params['mock_vicon']['wheel_max_speed'] == 0.8
    assert params['dog_controller']['dog_max_speed'] == 0.4
    assert params['dog_controller']['collision_margin'] == sc.collision_margin == 0.02
    assert params['sheep_simulator']['mode'] == 'virtual'


def test_robot_sheep_are_robots_of_mock_vicon():
    params = node_parameters(default_arena())
    assert params['mock_vicon']['robot_names'] == ['dog1', 'dog2', 'sheep1', 'sheep2', 'sheep3']
    assert params['sheep_simulator']['mode'] == 'robot'
    assert params['dog_controller']['sheep_mode'] == 'robot'


@pytest.mark.parametrize(
    'argv, named',
    [
        (['--mocap-drop', '2'], 'mocap_drop'),
        (['--sheep-mode', 'ghost'], 'sheep_mode'),
        (['--dog-max-speed', 'abc'], '--dog-max-speed'),
        (['--set', 'bogus=1'], 'bogus'),
        (['--controller', 'magic'], 'controller'),
        (['--seed', '-3'], 'seed'),
        (['--set', 'name=../../x'], 'name'),
        (['--realtime-factor', '0'], 'realtime-factor'),
        (['--collision-margin', 'wide'], '--collision-margin'),
        (['--collision-margin', '-1'], 'collision_margin'),
        (['--realtime-factor', '1e-6'], 'realtime-factor'),
        (['--duration', '1e300'], 'duration'),
        (['--set', 'substeps=1e9'], 'substeps'),
        (['--set', 'control_rate="20"'], 'control_rate'),
    ],
)
def test_bad_flags_exit_2_naming_them(argv, named, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and named in capsys.readouterr().err


def test_check_exits_1_on_a_breach_and_metrics_come_from_true_states(tmp_path, capsys):
    lost = [
        '--controller',
        'parked',
        '--dog-max-speed',
        '0.01',
        '--duration',
        '8',
        '--realtime-factor',
        'inf',
        '--out',
        str(tmp_path),
    ]
    assert main(lost + ['--check']) == 1
    metrics = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert not metrics['success']
    assert metrics['max_dog_speed'] <= 0.01 + 1e-6  # true, not noisy frames
    assert main(lost) == 0  # without --check


def test_an_unwritable_out_is_refused_before_the_run(tmp_path, capsys):
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    with pytest.raises(SystemExit) as exc:
        main(['--realtime-factor', 'inf', '--out', str(blocker / 'sub')])
    err = capsys.readouterr()
    assert exc.value.code == 2 and '--out' in err.err and 'breach' not in err.out


def test_a_run_in_which_the_dogs_never_got_a_pose_is_no_control_and_fails_check(tmp_path, capsys):
    blind = [
        '--mocap-drop',
        '1.0',
        '--duration',
        '2',
        '--realtime-factor',
        'inf',
        '--out',
        str(tmp_path),
    ]
    assert main(blind + ['--check']) == 1
    out = capsys.readouterr().out
    metrics = json.loads(out.strip().splitlines()[-1])
    assert metrics['error'].startswith('no control') and not metrics['success']
    assert 'NOT A RESULT: no control' in out


def test_foreign_publishers_on_its_topics_are_reported():
    context = Context()
    rclpy.init(context=context)
    try:
        intruder = rclpy.create_node('intruder', context=context)
        intruder.create_publisher(Clock, '/clock', 10)
        result = run_arena(default_arena().with_(duration=0.5), context=context)
        assert '/clock' in result.metrics['foreign_publishers']
        intruder.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.slow
def test_parallel_runs_on_one_domain_give_the_outcome_of_each_alone(tmp_path):
    """Two runs at once on one ROS domain (discovery across localhost allowed): same outcome."""
    env = dict(
        os.environ,
        PYTHONPATH=str(ROOT),
        ROS_DOMAIN_ID='77',
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
    )
    args = [
        sys.executable,
        '-m',
        'herding_ros.nodes.herding_sim',
        '--duration',
        '6',
        '--realtime-factor',
        'inf',
    ]

    def start(name, *extra):
        return subprocess.Popen(
            args + ['--out', str(tmp_path / name), *extra],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def result(proc):
        out, err = proc.communicate(timeout=600)
        return proc.returncode, json.loads(out.strip().splitlines()[-1]), err

    code, alone, _ = result(start('alone'))
    a, b = start('a'), start('b')
    (ca, ma, _), (cb, mb, _) = result(a), result(b)
    assert code == ca == cb == 0
    for m in (ma, mb):
        assert m['success'] == alone['success'] and not m['foreign_publishers']
        assert m['closest_zone_margin'] == pytest.approx(alone['closest_zone_margin'], abs=0.005)
        assert m['max_dog_speed'] == pytest.approx(alone['max_dog_speed'], abs=0.01)
    # The check can fail: two visible runs on one domain see each other and refuse.  Their
    # nodes hear both runs' clocks and poses, which makes each step slow on a loaded machine;
    # the check samples every simulated second, so 2 s of each are enough.
    a, b = start('va', '--visible', '--duration', '2'), start('vb', '--visible', '--duration', '2')
    codes = [result(p) for p in (a, b)]
    assert any(c == 3 and '/clock' in m['foreign_publishers'] for c, m, _ in codes)


def test_bag_records_every_topic_and_reads_back(tmp_path, capsys):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / 'run_bag'
    assert (
        main(
            [
                '--duration',
                '1',
                '--realtime-factor',
                'inf',
                '--out',
                str(tmp_path),
                '--bag',
                str(bag),
            ]
        )
        == 0
    )
    metrics = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
        assert {
            '/clock',
            '/dog1/cmd_vel',
            '/vicon/dog1/dog1',
            '/vicon/sheep1/sheep1',
            '/diagnostics',
        } <= topics
        assert reader.message_count == metrics['bag_messages'] > 100
        twists = [
            store.deserialize_cdr(raw, c.msgtype)
            for c, _, raw in reader.messages()
            if c.topic == '/dog1/cmd_vel'
        ]
    assert twists and all(abs(t.linear.x) <= 0.3 + 1e-9 for t in twists)
    assert any(t.linear.x != 0 for t in twists)
    with pytest.raises(SystemExit) as exc:  # never overwrite a bag
        main(['--duration', '1', '--out', str(tmp_path), '--bag', str(bag)])
    assert exc.value.code == 2


def test_a_team_kind_runs_one_dog_controller_per_dog(monkeypatch):
    """herding_sim --controller distributed: one node per dog, each commanding its own."""
    made = []
    real = herding_sim.dog_controllers

    def spy(*args):
        nodes = real(*args)
        made.extend(nodes)
        return nodes

    monkeypatch.setattr(herding_sim, 'dog_controllers', spy)
    scenario = default_arena().with_(duration=1.0, controller='distributed')
    result = herding_sim.run_arena(scenario)
    assert [n.own_names for n in made] == [['dog1'], ['dog2']]
    assert result.metrics['controller_ticks'] > 0 and result.metrics['error'] is None
    assert all(n.ticks > 0 and n.failures == 0 for n in made)
