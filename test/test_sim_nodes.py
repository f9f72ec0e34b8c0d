"""mock_vicon and sheep_simulator nodes: kinematics, imperfections, modes, safety."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TransformStamped, Twist
from rclpy.time import Time

from herding_ros.nodes.messages import pose_from_msg, twist
from herding_ros.nodes.mock_vicon import MockVicon
from herding_ros.nodes.sheep_simulator import SheepSimulator


def test_mock_vicon_integrates_unicycle_from_cmd_vel(ros):
    node = ros.add(
        MockVicon, robot_names=['r1'], initial_poses=[0.0, 0.0, math.pi / 2], mocap_rate=100.0
    )
    poses = ros.collect(PoseStamped, '/vicon/r1/r1', sensor=True)
    ros.advance(1.0, every=lambda: ros.publish(Twist, '/r1/cmd_vel', twist(0.2, 0.0), sensor=False))
    last = pose_from_msg(poses[-1])
    assert poses[-1].header.frame_id == 'map'
    assert abs(last.x) < 1e-6 and 0.1 < last.y < 0.25  # moved along +y at ~0.2 m/s
    assert last.theta == pytest.approx(math.pi / 2)
    assert len(poses) > 50
    assert node.rejected_commands == 0


def test_mock_vicon_rejects_non_finite_commands_and_times_out(ros):
    node = ros.add(MockVicon, robot_names=['r1'], initial_poses=[0.0, 0.0, 0.0], cmd_timeout=0.2)
    poses = ros.collect(PoseStamped, '/vicon/r1/r1', sensor=True)
    ros.advance(
        0.3, every=lambda: ros.publish(Twist, '/r1/cmd_vel', twist(float('nan'), 1.0), sensor=False)
    )
    assert node.rejected_commands > 0
    assert pose_from_msg(poses[-1]).x == 0.0
    ros.publish(Twist, '/r1/cmd_vel', twist(0.5, 0.0), sensor=False)
    ros.advance(0.8)  # no more commands: robot stops
    x1 = pose_from_msg(poses[-1]).x
    ros.advance(0.3)
    assert 0 < x1 < 0.5 * 0.3 and pose_from_msg(poses[-1]).x == pytest.approx(x1)


def test_mock_vicon_imperfections(ros):
    ros.add(
        MockVicon,
        robot_names=['r1'],
        initial_poses=[1.0, 2.0, 0.0],
        mocap_rate=100.0,
        mocap_noise=0.01,
        mocap_drop=0.5,
        mocap_latency=0.2,
        nan_probability=0.2,
        seed=3,
    )
    poses = ros.collect(PoseStamped, '/vicon/r1/r1', sensor=True)
    ros.advance(0.15)
    assert not poses  # latency holds frames back
    ros.advance(1.0)
    assert 20 < len(poses) < 90  # about half dropped
    xs = np.array([p.pose.position.x for p in poses])
    assert np.isnan(xs).any() and np.nanstd(xs) > 0.002


def test_mock_vicon_transform_stamped(ros):
    ros.add(
        MockVicon, robot_names=['r1'], initial_poses=[1.0, 2.0, 0.3], pose_type='TransformStamped'
    )
    msgs = ros.collect(TransformStamped, '/vicon/r1/r1', sensor=True)
    ros.advance(0.5, until=lambda: msgs)
    p = pose_from_msg(msgs[-1])
    assert (p.x, p.y) == (1.0, 2.0) and p.theta == pytest.approx(0.3)
    assert msgs[-1].child_frame_id == 'r1'


def test_virtual_sheep_wait_for_dogs_then_follow_the_model(ros):
    ros.add(
        SheepSimulator,
        sheep_names=['s1', 's2'],
        dog_names=['d1'],
        initial_positions=[1.0, 0.0, 1.0, 0.5],
        goal=[0.0, 0.0],
        sim_rate=100.0,
    )
    poses = {n: ros.collect(PoseStamped, f'/vicon/{n}/{n}', sensor=True) for n in ('s1', 's2')}
    ros.advance(0.4)
    assert poses['s1'] and pose_from_msg(poses['s1'][-1]).x == 1.0  # no dog pose: hold still
    ros.advance(1.0, every=lambda: ros.publish_pose('d1', 3.0, 3.0))
    s1 = pose_from_msg(poses['s1'][-1])
    assert s1.x < 0.9  # drawn to the goal


def test_robot_mode_drives_sheep_robots_and_stops_on_stale_poses(ros):
    node = ros.add(
        SheepSimulator,
        mode='robot',
        sheep_names=['s1'],
        dog_names=['d1'],
        goal=[0.0, 0.0],
        pose_timeout=0.2,
        max_linear_speed=0.3,
    )
    cmds = ros.collect(Twist, '/s1/cmd_vel')

    def publish():
        ros.publish_pose('s1', 1.0, 0.0, math.pi)  # facing the goal
        ros.publish_pose('d1', 2.0, 2.0, 0.0)

    ros.advance(0.6, every=publish)
    assert any(c.linear.x > 0 for c in cmds) and max(c.linear.x for c in cmds) <= 0.3 + 1e-9
    ros.advance(0.5)
    assert cmds[-1].linear.x == 0 and cmds[-1].angular.z == 0
    node.on_shutdown()


@pytest.mark.parametrize(
    'cls,params,match',
    [
        (SheepSimulator, {'mode': 'zombie'}, 'mode'),
        (
            SheepSimulator,
            {'sheep_names': ['a', 'b'], 'initial_positions': [0.0, 0.0]},
            'initial_positions',
        ),
        (
            SheepSimulator,
            {'sheep_names': ['a', 'b'], 'initial_positions': [0.0, 0.0, 0.0, 0.0]},
            'coincide',
        ),
        (MockVicon, {'robot_names': ['a'], 'initial_poses': [0.0, 0.0]}, 'initial_poses'),
        (MockVicon, {'mocap_drop': 1.5}, 'mocap_drop'),
        (MockVicon, {'mocap_rate': 0.0}, 'mocap_rate'),
    ],
)
def test_invalid_parameters(ros, cls, params, match):
    with pytest.raises(ValueError, match=match):
        ros.add(cls, **params)


@pytest.mark.parametrize('pose_type', ['PoseStamped', 'TransformStamped'])
def test_poses_read_from_serialized_bytes_equal_the_message(pose_type):
    """pose_from_cdr (the trackers' fast path) agrees with pose_from_msg on any frame names."""
    from rclpy.serialization import serialize_message

    from herding_ros.nodes.messages import pose_from_cdr, pose_msg

    rng = np.random.default_rng(0)
    for k in range(200):
        frame = 'w' * int(rng.integers(0, 12))
        child = 'r' * int(rng.integers(0, 12))
        x, y, th = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)
        msg = pose_msg(pose_type, x, y, th, Time(seconds=k).to_msg(), frame, child)
        got = pose_from_cdr(serialize_message(msg), pose_type == 'TransformStamped')
        want = pose_from_msg(msg)
        assert (got.x, got.y) == (want.x, want.y) and got.theta == pytest.approx(want.theta)
    bad = pose_msg(pose_type, float('nan'), 0.0, 0.0, Time().to_msg(), 'world', 'r')
    assert pose_from_cdr(serialize_message(bad), pose_type == 'TransformStamped') is None
    assert pose_from_cdr(b'\x00\x01', False) is None  # truncated
