"""Poses the controller can trust: stamps, jumps, re-anchoring, quaternions, one publisher."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from herding_ros.nodes.messages import pose_msg, yaw_from_quaternion
from herding_ros.nodes.pose_tracker import REANCHOR, PoseTracker


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _send(ros, x, y, stamp_ns, theta=0.0, name='d1'):
    ros.publish(
        PoseStamped,
        f'/vicon/{name}/{name}',
        pose_msg('PoseStamped', x, y, theta, _stamp(stamp_ns), 'map', name),
    )


def test_frames_handled_back_to_back_are_judged_by_their_stamps(ros):
    """100 Hz frames with 2 mm noise that arrive in bursts of three (one callback after
    the other, no time between them): none is taken for a jump."""
    tracker = PoseTracker(ros.node, ['d1'], '/vicon/{name}/{name}', 'PoseStamped', True, 1.0)
    rng = np.random.default_rng(1)
    t0 = ros.now_ns
    for k in range(300):
        x, y = 0.3 * k * 0.01 + rng.normal(0, 0.002), rng.normal(0, 0.002)
        _send(ros, x, y, t0 + k * 10_000_000)
        if k % 3 == 2:  # three frames land together
            ros.advance(0.03)
    assert tracker.implausible == 0 and tracker.dropped == 0


def test_a_teleport_is_rejected_and_a_replayed_pose_is_stale(ros):
    tracker = PoseTracker(ros.node, ['d1'], '/vicon/{name}/{name}', 'PoseStamped', True, 1.0)
    tracker.max_age = 0.5
    _send(ros, 0.0, 0.0, ros.now_ns)
    ros.advance(0.01)
    _send(ros, 0.3, 0.0, ros.now_ns)  # 0.3 m in 10 ms
    ros.advance(0.01)
    assert tracker.implausible == 1 and tracker.poses()[0, 0] == 0.0
    _send(ros, 0.01, 0.0, ros.now_ns - 600_000_000)  # stamped 0.6 s ago: a replay
    ros.advance(0.01)
    assert tracker.stale(0.5) == ['d1']


def test_one_absurd_first_pose_does_not_lock_a_robot_out(ros):
    tracker = PoseTracker(ros.node, ['d1'], '/vicon/{name}/{name}', 'PoseStamped', True, 1.0)
    _send(ros, 1e6, 1e6, ros.now_ns)  # the first frame is garbage
    ros.advance(0.01)
    for k in range(REANCHOR + 1):
        _send(ros, 0.5 + 0.001 * k, 0.2, ros.now_ns)
        ros.advance(0.01)
    assert tracker.poses()[0, :2] == pytest.approx([0.5 + 0.001 * REANCHOR, 0.2])


def test_quaternions_off_unit_norm_are_read_as_headings_or_refused():
    theta = 1.2
    q = (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2))
    assert yaw_from_quaternion(*q) == pytest.approx(theta)
    assert yaw_from_quaternion(*(1.03 * v for v in q)) == pytest.approx(theta)  # not misread
    assert yaw_from_quaternion(*(0.5 * v for v in q)) is None  # not a rotation


def test_a_second_publisher_on_a_pose_topic_stops_the_use_of_that_pose(ros):
    tracker = PoseTracker(ros.node, ['d1'], '/vicon/{name}/{name}', 'PoseStamped', True, 1.0)
    _send(ros, 0.0, 0.0, ros.now_ns)
    ros.advance(0.01)
    assert tracker.refresh_publishers() == {} and tracker.stale(0.5) == []
    stray = Node('stray_vicon', context=ros.context)
    pub = stray.create_publisher(PoseStamped, '/vicon/d1/d1', 10)
    try:
        contested = {}
        for _ in range(200):  # discovery is an event: wait for it
            ros.advance(0.01)
            contested = tracker.refresh_publishers()
            if contested:
                break
        assert 'stray_vicon' in ' '.join(contested['d1'])
        assert tracker.stale(0.5) == ['d1']
    finally:
        stray.destroy_publisher(pub)
        stray.destroy_node()
