"""sheep_simulator: sheep that follow ``sheepdynamics``, virtual or on real robots.

``mode: virtual`` integrates the sheep from the dogs' Vicon poses and publishes
each sheep's PoseStamped on its pose topic, exactly as motion capture would for a
real robot, so dog_controller cannot tell virtual from real sheep.  Until every
dog pose has arrived the virtual sheep hold still (they would otherwise walk
into the zone before the dogs are tracked).

``mode: robot`` drives physical sheep robots, as in the paper's hardware runs:
sheepdynamics at each sheep robot's offset point, from Vicon poses of sheep and
dogs, sent as cmd_vel through the offset-point map; zero Twist on stale poses
and at shutdown.

``~/enable`` (std_srvs/SetBool) and ``start_enabled`` are the same switch as
dog_controller's: while disabled, virtual sheep hold still (their poses are still
published) and sheep robots get zero commands, so the start order of the nodes
cannot decide a run: start everything disabled, then enable the dogs, then the sheep.
"""

from __future__ import annotations

import json
import sys

import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import SetBool, Trigger

from herding_ros.core.limits import cap_speed
from herding_ros.core.model import SheepModel
from herding_ros.core.unicycle import bumper, offset_point_command, offset_points
from herding_ros.nodes.messages import (
    COMMANDS,
    POSE_TYPES,
    ROBOT_LIMITS,
    SWITCH,
    TOPICS,
    Commands,
    check_templates,
    declare,
    declare_all,
    flat_points,
    pose_msg,
    refuse_unknown,
    topic_for,
)
from herding_ros.nodes.parameters import declare_spec
from herding_ros.nodes.pose_tracker import PoseTracker
from herding_ros.nodes.runner import run_node
from herding_ros.sim.arena import sheep_rk4_capped

#: The simulation's own parameters (name, default, description[, lo, hi]).
SIMULATION = (
    (
        'sheep_reach_margin',
        0.05,
        'robot mode: a sheep robot does not drive towards a body whose centre is within '
        '2 x robot_radius + this [m] (what two robots close over the loop latency and one tick)',
        0.0,
        1.0,
    ),
    ('sim_rate', 100.0, 'integration / publish rate [Hz]', 0.1, 5000.0),
    ('substeps', 5, 'RK4 sub-steps per period', 1, 1000),
    ('dog_offset_distance', 0.06, 'dogs repel from their offset point [m]', 0.0, 1.0),
    ('offset_distance', 0.06, 'sheep robots offset point (robot mode) [m]', 1e-3, 1.0),
)


class SheepSimulator(Node):
    """Virtual or robot sheep; parameters are documented in README.md."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sheep_simulator', **kwargs)
        p = {}
        p['mode'] = declare(self, 'mode', 'virtual', 'virtual (simulate) or robot (drive robots)')
        p['sheep_names'] = declare(self, 'sheep_names', ['sheep1'], 'names of the sheep')
        p['dog_names'] = declare(self, 'dog_names', ['dog1'], 'names of the dogs')
        p['initial_positions'] = declare(
            self, 'initial_positions', [1.0, 0.0], 'virtual sheep start, flat [x, y, ...] in m'
        )
        p.update(declare_all(self, TOPICS + COMMANDS + SWITCH))
        p.update(
            declare_spec(
                self, ('k_s', 'k_g', 'k_d', 'r_s', 'goal', 'sheep_max_speed', 'robot_radius')
            )
        )
        p.update(declare_all(self, SIMULATION))
        p.update(declare_all(self, ROBOT_LIMITS))  # robot mode
        if p['mode'] not in ('virtual', 'robot'):
            raise ValueError(f'parameter mode must be virtual or robot, got {p["mode"]!r}')
        refuse_unknown(self)
        check_templates(
            p,
            len(p['sheep_names']) + len(p['dog_names']),
            len(p['sheep_names']) if p['mode'] == 'robot' else 0,
        )
        self.p = p
        self.model = SheepModel(p['k_s'], p['k_g'], p['k_d'], p['r_s'], tuple(p['goal']))
        self.dogs = PoseTracker(self, p['dog_names'], p['pose_topic'], p['pose_type'], False)
        self.dt = 1.0 / p['sim_rate']
        if p['mode'] == 'virtual':
            self.xs = np.array(
                flat_points('initial_positions', p['initial_positions'], len(p['sheep_names'])),
                dtype=float,
            )
            self.model.velocity(self.xs, np.zeros((0, 2)))  # raises on coincident starts
            msg_type = POSE_TYPES[p['pose_type']]
            self.pose_pubs = [
                self.create_publisher(
                    msg_type, topic_for(p['pose_topic'], n), qos_profile_sensor_data
                )
                for n in p['sheep_names']
            ]
        else:
            self.sheep = PoseTracker(self, p['sheep_names'], p['pose_topic'], p['pose_type'], True)
            self.commands = Commands(
                self, p['cmd_vel_topic'], p['sheep_names'], p['cmd_vel_type'], p['cmd_vel_frame_id']
            )
        self.errors = 0
        self.enabled = p['start_enabled']
        self.enable_srv = self.create_service(SetBool, '~/enable', self._on_enable)
        self.status_srv = self.create_service(Trigger, '~/status', self._on_status)
        self.timer = self.create_timer(self.dt, self.tick)

    def _dog_points(self) -> np.ndarray | None:
        if self.dogs.stale(self.p['pose_timeout']):
            return None
        poses = self.dogs.poses()
        if self.p['dog_offset_distance'] > 0:
            return offset_points(poses, self.p['dog_offset_distance'])
        return poses[:, :2]

    def _on_enable(self, request, response):
        """``~/enable``: false holds every sheep still (robots: zero now) until true."""
        changed = bool(request.data) != self.enabled
        self.enabled = bool(request.data)
        if not self.enabled:
            self.on_shutdown()
        response.success = True
        response.message = 'enabled' if self.enabled else 'disabled: every sheep held still'
        if changed:
            self.get_logger().warning(f'sheep_simulator {response.message} (~/enable)')
        return response

    def status(self) -> dict:
        """What ``herding_ctl status`` prints."""
        trackers = [self.dogs] + ([self.sheep] if self.p['mode'] == 'robot' else [])
        stale = [n for t in trackers for n in t.stale(self.p['pose_timeout'])]
        rejected = {n: c for t in trackers for n, c in t.rejected.items()}
        state = (
            'DISABLED: every sheep held still'
            if not self.enabled
            else f'waiting for poses {stale}'
            if stale
            else f'{self.p["mode"]} sheep moving'
        )
        return {
            'node': self.get_fully_qualified_name(),
            'kind': 'sheep_simulator',
            'enabled': self.enabled,
            'state': state,
            'mode': self.p['mode'],
            'sim_rate_hz': self.p['sim_rate'],
            'stale_poses': stale,
            'rejected_poses': rejected,
            'errors': self.errors,
        }

    def _on_status(self, request, response):
        """``~/status`` (std_srvs/Trigger): ``status()`` as JSON in the message."""
        response.success = True
        response.message = json.dumps(self.status())
        return response

    def tick(self) -> None:
        if self.p['mode'] == 'virtual':
            self._tick_virtual()
        else:
            self._tick_robot()

    def _tick_virtual(self) -> None:
        xd = self._dog_points()
        if xd is not None and self.enabled:
            h = self.dt / self.p['substeps']
            try:
                for _ in range(self.p['substeps']):
                    self.xs = sheep_rk4_capped(
                        self.model, self.xs, xd, h, self.p['sheep_max_speed']
                    )
            except ValueError as exc:
                self.errors += 1
                self.get_logger().error(f'sheep not advanced: {exc}', throttle_duration_sec=2.0)
        stamp = self.get_clock().now().to_msg()
        for name, pub, (x, y) in zip(self.p['sheep_names'], self.pose_pubs, self.xs):
            pub.publish(pose_msg(self.p['pose_type'], x, y, 0.0, stamp, self.p['frame_id'], name))

    def _tick_robot(self) -> None:
        xd = self._dog_points()
        if not self.enabled or xd is None or self.sheep.stale(self.p['pose_timeout']):
            self.on_shutdown()
            return
        poses = self.sheep.poses()
        pts = offset_points(poses, self.p['offset_distance'])
        reach = 2.0 * self.p['robot_radius'] + self.p['sheep_reach_margin']
        try:
            u = cap_speed(self.model.velocity(pts, xd), self.p['sheep_max_speed'])
            u = bumper(u, poses, np.r_[poses[:, :2], self.dogs.poses()[:, :2]], reach)
        except ValueError as exc:
            self.errors += 1
            self.get_logger().error(f'sheep robots stopped: {exc}', throttle_duration_sec=2.0)
            self.on_shutdown()
            return
        for k in range(len(poses)):
            v, w = offset_point_command(
                u[k],
                poses[k, 2],
                self.p['offset_distance'],
                self.p['max_linear_speed'],
                self.p['max_angular_speed'],
            )
            self.commands.send(k, v, w)

    def on_shutdown(self) -> None:
        """Robot mode: stop every sheep robot."""
        if hasattr(self, 'commands'):
            self.commands.zero()


def main(args=None) -> int:
    return run_node(SheepSimulator, 'sheep_simulator', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
