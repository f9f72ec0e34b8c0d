"""mock_vicon: the arena and its motion capture, for robots that do not exist.

For each robot it integrates unicycle kinematics from the robot's latest
``cmd_vel`` and publishes its pose at ``mocap_rate`` in frame ``frame_id``, as a Vicon
receiver would.  Imperfections can be switched on to exercise the controller's
watchdog and filtering: Gaussian position and heading noise, dropped frames, latency
(the scenario keys ``mocap_noise``, ``mocap_heading_noise``, ``mocap_drop``,
``mocap_latency``, same names, defaults and ranges), NaN frames.  A robot whose last command is older than ``cmd_timeout`` stops, like a
Khepera's own watchdog.  Robots are bodies of ``robot_radius`` (sim/contact.py, the
same as the arena loop's): they push each other, never overlap, never pass a
wall, and every contact is counted.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from dataclasses import fields

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from herding_ros.core.barriers import check_bounds
from herding_ros.core.unicycle import diff_drive_limit, unicycle_step
from herding_ros.nodes.messages import (
    COMMANDS,
    POSE_TYPES,
    TOPICS,
    check_templates,
    declare,
    declare_all,
    flat_points,
    pose_msg,
    refuse_unknown,
    topic_for,
)
from herding_ros.nodes.parameters import declare_number
from herding_ros.nodes.runner import run_node
from herding_ros.sim.contact import Bodies
from herding_ros.sim.scenario import Scenario, SensingSettings

#: Scenario fields mock_vicon takes under their own names, the scenario's sensing group:
#: the one mapping from a scenario's motion capture to the node (herding_sim passes them
#: through by name).
MOCAP_KEYS = SensingSettings.own_fields()


#: The simulated robots' own parameters (name, default, description[, lo, hi]).
ROBOTS = (
    ('nan_probability', 0.0, 'probability a frame carries NaN (occlusion)', 0.0, 1.0),
    ('cmd_timeout', 0.5, 'robot stops without commands [s]', 1e-3, 60.0),
    ('max_linear_speed', 1.0, 'robot top |v| [m/s]', 1e-3, 100.0),
    ('max_angular_speed', 20.0, 'robot top |w|', 1e-3, 1000.0),
    ('wheel_base', 0.1054, 'distance between the wheels [m]', 1e-3, 10.0),
    (
        'wheel_max_speed',
        0.0,
        "each wheel's top speed [m/s]; v and omega saturate together (0 = off)",
        0.0,
        100.0,
    ),
    ('arena', [], 'walls [xmin, xmax, ymin, ymax] the robots cannot pass ([] = none)'),
    ('robot_radius', 0.07, "robot body's radius [m]", 0.0, 1.0),
    ('seed', 0, 'random seed of noise and drops', 0, 2**31 - 1),
)


class MockVicon(Node):
    """Unicycle robots driven by cmd_vel, observed by a simulated motion-capture system."""

    def __init__(self, **kwargs) -> None:
        super().__init__('mock_vicon', **kwargs)
        p = {}
        p['robot_names'] = declare(self, 'robot_names', ['dog1'], 'robots to simulate')
        # The motion capture's imperfections, as the scenario keys of the same names.
        p.update(
            {f.name: declare_number(self, f) for f in fields(Scenario) if f.name in MOCAP_KEYS}
        )
        p['initial_poses'] = declare(
            self, 'initial_poses', [0.0, 0.0, 0.0], 'flat [x, y, theta, ...] in m and rad'
        )
        p.update(declare_all(self, TOPICS + COMMANDS[:1]))
        p.update(declare_all(self, ROBOTS))
        self.arena = check_bounds('parameter arena', p['arena']) if p['arena'] else None
        refuse_unknown(self)
        check_templates(p, len(p['robot_names']), len(p['robot_names']))
        self.p = p
        names = p['robot_names']
        self.poses = np.array(flat_points('initial_poses', p['initial_poses'], len(names), 3))
        # Bodies that touch (sim/contact.py), the same as the arena loop's.
        self.bodies = Bodies(len(names), p['robot_radius'], self.arena)
        self.bodies.check_apart(self.poses[:, :2], list(names))
        self.bodies.resolve(self.poses[:, :2])
        self.cmd = np.zeros((len(names), 2))
        self.cmd_time = [None] * len(names)
        self.rng = np.random.default_rng(p['seed'])
        self.queue: deque = deque()
        self.rejected_commands = 0
        msg_type = POSE_TYPES[p['pose_type']]
        self.pubs = [
            self.create_publisher(msg_type, topic_for(p['pose_topic'], n), qos_profile_sensor_data)
            for n in names
        ]
        self.subs = [
            self.create_subscription(
                Twist, topic_for(p['cmd_vel_topic'], n), lambda m, k=k: self._on_cmd(k, m), 10
            )
            for k, n in enumerate(names)
        ]
        self.dt = 1.0 / p['mocap_rate']
        self.timer = self.create_timer(self.dt, self.tick)

    def _on_cmd(self, k: int, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.rejected_commands += 1
            self.get_logger().error(
                f'non-finite cmd_vel for {self.p["robot_names"][k]}: stopped',
                throttle_duration_sec=2.0,
            )
            v = w = 0.0
        # A real robot saturates at its top speed (both wheels: v and omega together).
        v = float(np.clip(v, -self.p['max_linear_speed'], self.p['max_linear_speed']))
        w = float(np.clip(w, -self.p['max_angular_speed'], self.p['max_angular_speed']))
        if self.p['wheel_max_speed'] > 0:
            v, w = diff_drive_limit(v, w, self.p['wheel_base'], self.p['wheel_max_speed'])
        self.cmd[k] = (v, w)
        self.cmd_time[k] = self.get_clock().now().nanoseconds

    def tick(self) -> None:
        now = self.get_clock().now()
        for k in range(len(self.poses)):
            t = self.cmd_time[k]
            if t is None or (now.nanoseconds - t) * 1e-9 > self.p['cmd_timeout']:
                self.cmd[k] = 0.0
            self.poses[k] = unicycle_step(self.poses[k], self.cmd[k, 0], self.cmd[k, 1], self.dt)
        self.bodies.resolve(self.poses[:, :2])  # in place: no overlap, none through a wall
        release = now.nanoseconds + int(self.p['mocap_latency'] * 1e9)
        for k, name in enumerate(self.p['robot_names']):
            if self.rng.uniform() < self.p['mocap_drop']:
                continue
            x, y, th = self.poses[k]
            if self.p['mocap_noise'] > 0:
                x, y = np.array([x, y]) + self.rng.normal(0.0, self.p['mocap_noise'], 2)
            if self.p['mocap_heading_noise'] > 0:
                th = th + self.rng.normal(0.0, self.p['mocap_heading_noise'])
            if self.rng.uniform() < self.p['nan_probability']:
                x = y = float('nan')
            msg = pose_msg(self.p['pose_type'], x, y, th, now.to_msg(), self.p['frame_id'], name)
            self.queue.append((release, k, msg))
        while self.queue and self.queue[0][0] <= now.nanoseconds:
            _, k, msg = self.queue.popleft()
            self.pubs[k].publish(msg)


def main(args=None) -> int:
    return run_node(MockVicon, 'mock_vicon', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
