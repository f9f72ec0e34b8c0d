"""An operator's day: a late enable with sheep already inside, one switch for every node,
herding_ctl against running nodes, stamped commands, markers that show the state."""

import math
import os
import threading

import pytest
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from visualization_msgs.msg import MarkerArray

from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.messages import pose_from_msg
from herding_ros.nodes.sheep_simulator import SheepSimulator

PARAMS = dict(
    sheep_names=['s1'],
    dog_names=['d1'],
    zones=[0.0, 0.0, 0.3],
    goal=[0.0, 0.0],
    control_rate=20.0,
    max_linear_speed=0.3,
    max_angular_speed=3.0,
)


def test_a_late_enable_with_a_sheep_inside_drives_the_dog_instead_of_stranding_it(ros):
    """The sheep walked into the zone while the dogs were disabled: on enable the
    controller names it and commands the dog (no 'no command' tick)."""
    node = ros.add(DogController, **PARAMS, start_enabled=False)
    cmds = ros.collect(Twist, '/d1/cmd_vel')

    def feed():
        ros.publish_pose('s1', 0.1, 0.05)  # 0.19 m inside zone 0
        ros.publish_pose('d1', 1.2, 0.4, math.pi)

    ros.advance(0.5, every=feed)
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)
    assert ros.call_enable(node, True).success
    del cmds[:]
    ros.advance(1.0, every=feed)
    assert node.failures == 0
    assert any(abs(c.linear.x) > 0.05 for c in cmds)
    assert all(math.isfinite(c.linear.x) and abs(c.linear.x) <= 0.3 + 1e-9 for c in cmds)
    assert node._intruders == {(0, 'zone 0')}
    assert 'expelling 1 sheep' in node.state


def test_sheep_simulator_holds_still_until_enabled(ros):
    node = ros.add(
        SheepSimulator,
        sheep_names=['s1'],
        dog_names=['d1'],
        initial_positions=[1.0, 0.0],
        goal=[0.0, 0.0],
        start_enabled=False,
    )
    poses = ros.collect(PoseStamped, '/vicon/s1/s1', sensor=True)
    dog = lambda: ros.publish_pose('d1', 3.0, 3.0)  # noqa: E731
    ros.advance(0.5, every=dog)
    assert poses and pose_from_msg(poses[-1]).x == 1.0  # disabled: held still
    assert not node.status()['enabled'] and 'DISABLED' in node.status()['state']
    assert ros.call_enable(node, True).success
    ros.advance(0.5, every=dog)
    assert pose_from_msg(poses[-1]).x < 0.99  # enabled: walks to the goal
    assert poses[-1].header.frame_id == 'map'


def test_sheep_robots_get_zero_while_disabled(ros):
    node = ros.add(
        SheepSimulator,
        mode='robot',
        sheep_names=['s1'],
        dog_names=['d1'],
        goal=[0.0, 0.0],
        max_linear_speed=0.3,
    )
    cmds = ros.collect(Twist, '/s1/cmd_vel')

    def feed():
        ros.publish_pose('s1', 1.0, 0.0, math.pi)
        ros.publish_pose('d1', 2.0, 2.0, 0.0)

    ros.advance(0.4, every=feed)
    assert any(c.linear.x > 0 for c in cmds)
    assert ros.call_enable(node, False).success
    del cmds[:]
    ros.advance(0.4, every=feed)
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)


def test_stamped_commands_carry_the_clock_and_frame(ros):
    ros.add(
        DogController,
        **PARAMS,
        cmd_vel_type='TwistStamped',
        cmd_vel_frame_id='d1/base',
        controller='practical',
        dog_max_speed=0.3,
    )  # its nominal moves the dog at once
    cmds = ros.collect(TwistStamped, '/d1/cmd_vel')

    def feed():
        ros.publish_pose('s1', 0.8, 0.05)
        ros.publish_pose('d1', 1.2, 0.4, math.pi)

    assert ros.advance(1.0, until=lambda: len(cmds) > 5, every=feed)
    assert all(c.header.frame_id == 'd1/base' for c in cmds)
    stamps = [c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for c in cmds]
    assert stamps == sorted(stamps) and stamps[0] > 0
    assert any(c.twist.linear.x != 0 for c in cmds)


def test_bad_command_type_is_refused_by_name(ros):
    with pytest.raises(ValueError, match='cmd_vel_type'):
        ros.add(DogController, **PARAMS, cmd_vel_type='Twists')


def test_markers_show_the_state_in_the_frame_asked_for(ros):
    node = ros.add(DogController, **PARAMS, frame_id='vicon_world', start_enabled=False)
    marks = ros.collect(MarkerArray, '/herding/markers')

    def feed():
        ros.publish_pose('s1', 0.8, 0.05)
        ros.publish_pose('d1', 1.2, 0.4, math.pi)

    ros.advance(0.8, every=feed)
    states = [m.text for ma in marks for m in ma.markers if m.ns == 'state']
    assert states and all(s.startswith('DISABLED') for s in states)
    spaces = {m.ns for ma in marks for m in ma.markers}
    assert {'dogs', 'sheep'} <= spaces  # robots drawn while disabled
    assert {m.header.frame_id for ma in marks for m in ma.markers} == {'vicon_world'}
    ros.call_enable(node, True)
    del marks[:]
    ros.advance(0.8, every=feed)
    states = [m.text for ma in marks for m in ma.markers if m.ns == 'state']
    assert states and states[-1].startswith('paper: solved')


# -- herding_ctl against running nodes -------------------------------------------------------
# herding_ctl is another participant: these tests let discovery reach it on this host only.


@pytest.fixture
def graph(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))
    from ros_helpers import RosHarness

    h = RosHarness(sim_time=False)
    yield h
    h.close()


def _ctl(graph, *argv) -> int:
    """Run herding_ctl in a thread while the test's nodes spin; its exit code."""
    from herding_ros.nodes import herding_ctl

    out = {}
    t = threading.Thread(target=lambda: out.setdefault('rc', herding_ctl.main(list(argv))))
    t.start()
    graph.spin(120.0, until=lambda: not t.is_alive())
    t.join()
    return out['rc']


def test_herding_ctl_disables_enables_and_reports_every_node(graph, capsys):
    dog = graph.add(DogController, **PARAMS)
    sheep = graph.add(
        SheepSimulator,
        sheep_names=['s1'],
        dog_names=['d1'],
        initial_positions=[1.0, 0.0],
        namespace='/lab',
    )
    cmds = graph.collect(Twist, '/d1/cmd_vel')
    assert _ctl(graph, 'disable') == 0
    assert not dog.enabled and not sheep.enabled
    out = capsys.readouterr().out
    assert '/dog_controller: disabled' in out and '/lab/sheep_simulator: disabled' in out
    assert cmds and cmds[-1].linear.x == 0 and cmds[-1].angular.z == 0  # zero at once
    assert _ctl(graph, 'enable', '--namespace', '/lab') == 0
    assert sheep.enabled and not dog.enabled  # only the namespace asked
    assert _ctl(graph, 'status') == 0
    out = capsys.readouterr().out
    assert 'DISABLED' in out and 'controller: paper' in out and 'stale_poses' in out


def test_herding_ctl_set_is_validated_by_the_node(graph, capsys):
    dog = graph.add(DogController, **PARAMS)
    assert _ctl(graph, 'set', 'dog_controller', 'max_linear_speed', '0.2') == 0
    assert dog.params['max_linear_speed'] == 0.2
    assert _ctl(graph, 'set', 'dog_controller', 'max_linear_speed', '0.9') == 1
    assert 'loosen' in capsys.readouterr().out
    assert dog.params['max_linear_speed'] == 0.2


def test_herding_ctl_with_no_node_exits_2_with_one_line(graph, capsys):
    assert _ctl(graph, '--timeout', '1', 'disable') == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no herding node answers' in err[0]
    assert _ctl(graph, '--timeout', '0', 'status') == 2
    assert _ctl(graph, '--timeout', '1', 'set', 'no such node', 'k', '1') == 2
    assert 'is not a node name' in capsys.readouterr().err


# -- ranges that are physical ----------------------------------------------------------------


@pytest.mark.parametrize(
    'changes, word',
    [
        (dict(zones=[[5.0, 0.0, 0.3]], arena=[-1.0, 1.0, -1.0, 1.0]), 'zones[0] centre'),
        (dict(pens=[[0.0, 3.0, 0.3]], zones=[], arena=[-1.0, 1.0, -1.0, 1.0]), 'pens[0] centre'),
        (dict(zones=[1e308, 1e308, 1e308]), 'zones values'),
        (dict(zones=[0.0, 0.0, 0.3] * 65), 'at most 64'),
        (dict(zones=[0.0] * 300_000), 'at most 64'),
        (dict(goal=[1e5, 0.0]), 'goal'),
    ],
)
def test_off_table_and_absurd_geometry_is_refused_by_name(changes, word):
    from herding_ros.control.registry import ControlSpec

    with pytest.raises(ValueError, match=word.replace('[', r'\[').replace(']', r'\]')):
        ControlSpec(**{'zones': [[0.0, 0.0, 0.3]], **changes})


def test_a_huge_zone_array_is_refused_live_without_a_lost_tick(ros):
    from rclpy.parameter import Parameter

    node = ros.add(DogController, **PARAMS)
    [res] = node.set_parameters([Parameter('zones', value=[0.5] * 300_000)])
    assert not res.successful and 'at most 64' in res.reason
    assert node.spec.zones == [(0.0, 0.0, 0.3)]


def test_a_control_rate_the_loop_cannot_hold_is_refused(ros):
    from rclpy.parameter import Parameter

    node = ros.add(DogController, **PARAMS)
    node._tick_cost = 0.004  # as if a tick took 4 ms on this machine
    [res] = node.set_parameters([Parameter('control_rate', value=1000.0)])
    assert not res.successful and 'at most 125 Hz' in res.reason
    [res] = node.set_parameters([Parameter('control_rate', value=100.0)])
    assert res.successful and node.spec.control_rate == 100.0


def test_too_many_robot_names_exit_at_start(ros):
    with pytest.raises(ValueError, match='at most 100'):
        ros.add(DogController, **{**PARAMS, 'sheep_names': [f's{i}' for i in range(101)]})


def test_the_readme_params_template_is_valid_yaml_and_starts_the_node(ros):
    from pathlib import Path

    import yaml

    text = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    block = text.split('```yaml\n', 1)[1].split('```', 1)[0]
    params = yaml.safe_load(block)['dog_controller']['ros__parameters']
    assert params['cmd_vel_topic'] == '/{name}/cmd_vel'  # a string, not a YAML mapping
    node = ros.add(DogController, **params)
    assert not node.enabled and node.spec.controller == 'practical'
