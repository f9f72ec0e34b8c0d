"""dog_controller: Vicon poses -> offset points -> CBF-QP -> (v, omega) -> Twist per dog.

Safety: a malformed or non-finite pose is dropped (logged, throttled); while any
pose the controller needs is older than ``pose_timeout`` every dog gets a zero
Twist; a failed QP gives the core's zero fallback and an ERROR diagnostic; on
shutdown (SIGINT) every dog gets a final zero Twist.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from herding_ros.controller import HerdingController
from herding_ros.design import check_design, choose_p1_p2
from herding_ros.model import SheepModel
from herding_ros.nodes.messages import (declare, diagnostic, flat_discs, markers, topic_for,
                                        twist)
from herding_ros.nodes.pose_tracker import PoseTracker
from herding_ros.nodes.runner import run_node
from herding_ros.policies import controller_for, policy_for
from herding_ros.practical import PracticalSettings
from herding_ros.unicycle import offset_point_command, offset_points


class DogController(Node):
    """The herding controller node; parameters are documented in README.md."""

    def __init__(self, **kwargs) -> None:
        super().__init__('dog_controller', **kwargs)
        p = self._declare_parameters()
        self.params = p
        model = SheepModel(p['k_s'], p['k_g'], p['k_d'], p['r_s'], tuple(p['goal']))
        self.zones = flat_discs('zones', p['zones'])
        self.pens = flat_discs('pens', p['pens'])
        if not self.zones and not self.pens:
            raise ValueError('give at least one keep-out zone (zones) or keep-in pen (pens)')
        self.controller = self._make_controller(model, p)
        self.policy = self._make_policy(p)
        self.sheep = PoseTracker(self, p['sheep_names'], p['pose_topic'], p['pose_type'], False)
        self.dogs = PoseTracker(self, p['dog_names'], p['pose_topic'], p['pose_type'], True)
        self.cmd_pubs = [self.create_publisher(Twist, topic_for(p['cmd_vel_topic'], n), 10)
                         for n in p['dog_names']]
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.marker_pub = self.create_publisher(MarkerArray, '/herding/markers', 10)
        self.ticks = 0
        self.failures = 0
        self.stale_ticks = 0
        self.last_result = None
        self.design_checked = False
        self.timer = self.create_timer(1.0 / p['rate_hz'], self.tick)
        self.get_logger().info(
            f"herding {len(p['sheep_names'])} sheep with {len(p['dog_names'])} dogs at "
            f"{p['rate_hz']:g} Hz, controller={p['controller']}, zones={self.zones}, "
            f"pens={self.pens}, compiled={self.controller.compiled}")

    def _declare_parameters(self) -> dict:
        d = {}
        d['sheep_names'] = declare(self, 'sheep_names', ['sheep1'], 'names of the sheep robots')
        d['dog_names'] = declare(self, 'dog_names', ['dog1'], 'names of the dog robots')
        d['pose_topic'] = declare(self, 'pose_topic', '/vicon/{name}/{name}',
                                  'pose topic template; {name} is replaced by a robot name')
        d['pose_type'] = declare(self, 'pose_type', 'PoseStamped',
                                 'PoseStamped (ros2-vicon-receiver) or TransformStamped '
                                 '(vicon_bridge)')
        d['cmd_vel_topic'] = declare(self, 'cmd_vel_topic', '/{name}/cmd_vel',
                                     'Twist topic template for each dog')
        d['k_s'] = declare(self, 'k_s', 0.3, 'sheep cohesion gain', 0.0, 1e3)
        d['k_g'] = declare(self, 'k_g', 1.0, 'sheep goal gain', 0.0, 1e3)
        d['k_d'] = declare(self, 'k_d', 0.08, 'sheep repulsion from dogs', 0.0, 1e3)
        d['r_s'] = declare(self, 'r_s', 0.15, 'sheep safety radius [m]', 1e-3, 10.0)
        d['goal'] = declare(self, 'goal', [0.0, 0.0], 'sheep goal [x, y] in m')
        d['zones'] = declare(self, 'zones', [0.0, 0.0, 0.3], 'keep-out discs, flat [x, y, r, ...]')
        d['pens'] = declare(self, 'pens', [], 'keep-in discs, flat [x, y, r, ...]')
        d['p1'] = declare(self, 'p1', 3.0, 'barrier pole p1 (eq:condition_on_p1); 0 = choose '
                          'from the first full set of poses', 0.0, 1e3)
        d['p2'] = declare(self, 'p2', 3.0, 'barrier pole p2 (eq:condition_on_p2); 0 = choose '
                          'from the first full set of poses', 0.0, 1e3)
        d['gamma'] = declare(self, 'gamma', 5.0, 'collision barrier gain', 1e-6, 1e3)
        d['collision_avoidance'] = declare(self, 'collision_avoidance', True,
                                           'add dog-sheep collision rows (allcol)')
        d['dog_separation'] = declare(self, 'dog_separation', 0.0,
                                      'dog-dog separation radius [m], 0 = off', 0.0, 10.0)
        d['controller'] = declare(self, 'controller', 'paper', 'paper or practical')
        d['rate_hz'] = declare(self, 'rate_hz', 50.0, 'control rate [Hz]', 0.1, 1000.0)
        d['offset_distance'] = declare(self, 'offset_distance', 0.06,
                                       'offset point ahead of the axle [m]', 1e-3, 1.0)
        d['max_linear_speed'] = declare(self, 'max_linear_speed', 0.5,
                                        'cap on |v| [m/s]', 1e-3, 10.0)
        d['max_angular_speed'] = declare(self, 'max_angular_speed', 4.0,
                                         'cap on |omega| [rad/s]', 1e-3, 100.0)
        d['pose_timeout'] = declare(self, 'pose_timeout', 0.5,
                                    'zero Twist when a pose is older [s]', 1e-3, 60.0)
        if d['pose_type'] not in ('PoseStamped', 'TransformStamped'):
            raise ValueError(f"parameter pose_type must be PoseStamped or TransformStamped, "
                             f"got {d['pose_type']!r}")
        if d['controller'] not in ('paper', 'practical'):
            raise ValueError(f"parameter controller must be paper or practical, "
                             f"got {d['controller']!r}")
        d['practical'] = self._declare_practical()
        for key in ('sheep_names', 'dog_names'):
            if not d[key] or len(set(d[key])) != len(d[key]) or not all(d[key]):
                raise ValueError(f'parameter {key} must be non-empty, unique names')
        if set(d['sheep_names']) & set(d['dog_names']):
            raise ValueError('a robot cannot be both a sheep and a dog')
        if len(d['goal']) != 2:
            raise ValueError(f"parameter goal must be [x, y], got {d['goal']}")
        return d

    def _declare_practical(self) -> PracticalSettings:
        """``practical.<field>`` for every PracticalSettings field (a ``practical:`` map in YAML).

        The same names and defaults as the study's ``practical:`` config, so a setting
        measured in the Monte Carlo study is set on the robots under the same name.
        """
        values = {}
        for f in dataclasses.fields(PracticalSettings):
            values[f.name] = declare(self, f'practical.{f.name}', f.default,
                                     f'practical controller: PracticalSettings.{f.name} '
                                     '(README, "The practical controller")')
        try:
            return PracticalSettings(**values)
        except ValueError as exc:
            raise ValueError(f'parameter practical.*: {exc}') from None

    def _make_controller(self, model: SheepModel, p: dict) -> HerdingController:
        return controller_for(p['controller'], model, len(p['sheep_names']),
                              len(p['dog_names']), self.zones, self.pens,
                              p['max_linear_speed'], settings=p['practical'],
                              p1=p['p1'] or 3.0, p2=p['p2'] or 3.0,
                              gamma=p['gamma'], collision=p['collision_avoidance'],
                              dog_separation=p['dog_separation'] or None)

    def _make_policy(self, p: dict):
        return policy_for(p['controller'], self.controller, self.zones, self.pens,
                          p['max_linear_speed'], p['rate_hz'], p['practical'])

    # -- control loop ------------------------------------------------------------------
    def tick(self) -> None:
        """One control period; always publishes one Twist per dog."""
        self.ticks += 1
        p = self.params
        stale = self.sheep.stale(p['pose_timeout']) + self.dogs.stale(p['pose_timeout'])
        if stale:
            self.stale_ticks += 1
            self.get_logger().warning(f'stale or missing poses {stale}: dogs stopped',
                                      throttle_duration_sec=2.0)
            self.publish_zero()
            self._diagnose(DiagnosticStatus.WARN, f'stale poses: {stale}', {})
            return
        sheep_xy = self.sheep.poses()[:, :2]
        dog_poses = self.dogs.poses()
        dog_xy = offset_points(dog_poses, p['offset_distance'])
        try:
            self._check_design_once(sheep_xy, dog_xy)
            out = self.policy(sheep_xy, dog_xy)
        except ValueError as exc:               # includes coincident agents
            self.failures += 1
            self.get_logger().error(f'no command this tick: {exc}', throttle_duration_sec=2.0)
            self.publish_zero()
            self._diagnose(DiagnosticStatus.ERROR, str(exc), {})
            return
        u = np.asarray(out.u, dtype=float)
        if not out.ok or not np.isfinite(u).all():
            self.failures += 1
            u = np.zeros_like(u)
        for k, pub in enumerate(self.cmd_pubs):
            v, w = offset_point_command(u[k], dog_poses[k, 2], p['offset_distance'],
                                        p['max_linear_speed'], p['max_angular_speed'])
            pub.publish(twist(v, w))
        self.last_result = out
        if self.ticks % max(1, int(p['rate_hz'] / 5)) == 0 or not out.ok:
            level = (DiagnosticStatus.ERROR if not out.ok else
                     DiagnosticStatus.WARN if out.status in ('relaxed', 'collision_only')
                     else DiagnosticStatus.OK)
            self._diagnose(level, out.status, {
                'qp_status': out.status, 'solve_time_us': f'{out.solve_time * 1e6:.1f}',
                'min_barrier': f'{out.min_barrier:.6g}', 'max_slack': f'{out.max_slack:.6g}',
                'qp_failures': self.failures, 'dropped_poses': self.sheep.dropped + self.dogs.dropped})
            self.marker_pub.publish(markers(self.zones, self.pens, sheep_xy, dog_xy,
                                            self.get_clock().now().to_msg()))

    def _check_design_once(self, sheep_xy, dog_xy) -> None:
        if self.design_checked:
            return
        self.design_checked = True
        if self.params['p1'] == 0 or self.params['p2'] == 0:
            p1, p2 = choose_p1_p2(self.controller, sheep_xy, dog_xy)
            self.controller.set_gains(p1=self.params['p1'] or p1, p2=self.params['p2'] or p2)
            self.get_logger().info(f'chose p1 = {self.controller.p1:.3f}, '
                                   f'p2 = {self.controller.p2:.3f} from the initial poses')
        report = check_design(self.controller, sheep_xy, dog_xy)
        for v in report.violations:
            self.get_logger().warning(f'design check at the first full set of poses: {v}')

    def _diagnose(self, level: int, message: str, values: dict) -> None:
        self.diag_pub.publish(diagnostic('herding_ros: dog_controller', level, message, values,
                                         self.get_clock().now().to_msg()))

    def publish_zero(self) -> None:
        """Zero Twist to every dog."""
        for pub in self.cmd_pubs:
            pub.publish(twist())

    def on_shutdown(self) -> None:
        """Final commands before the process exits: stop every dog.

        The process exits right after this, so wait (briefly) until every robot's
        reliable subscription has acknowledged the zero: otherwise the last message
        can die with the publisher and a robot keeps its last non-zero command.
        """
        self.publish_zero()
        for pub in self.cmd_pubs:
            pub.wait_for_all_acked(Duration(seconds=0.5))


def main(args=None) -> int:
    """Run the node; Ctrl-C sends every dog a zero Twist and exits 0."""
    return run_node(DogController, 'dog_controller', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
