"""sheep_estimator: identify the sheep's dynamics from live poses, without controlling.

For operators who want to know their sheep robots (or animals) before defending:
the same ``SheepModelEstimator`` the adaptive controller uses, fed with one frame
of every sheep's and dog's pose ``estimate_rate`` times a second.  The estimate,
each parameter's standard deviation and whether the data determine it go to
/diagnostics (1 Hz) and to the log every ``report_period`` seconds and at exit.
It publishes no command: dogs can be driven by hand or by any other controller.
"""

from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from herding_ros.control.registry import ControlSpec
from herding_ros.core.estimation import FRAMES, SheepModelEstimator
from herding_ros.core.unicycle import offset_points
from herding_ros.nodes.messages import (
    check_templates,
    declare_all,
    diagnostic,
    diagnostic_values,
    refuse_unknown,
)
from herding_ros.nodes.parameters import declare_spec
from herding_ros.nodes.pose_tracker import PoseTracker
from herding_ros.nodes.runner import run_node

#: The prior and how sheep are seen: the ControlSpec fields this node reads.
PRIOR_FIELDS = (
    'k_s',
    'k_g',
    'k_d',
    'r_s',
    'goal',
    'sheep_mode',
    'offset_distance',
    'sheep_max_speed',
)


#: The node's own parameters (name, default, description[, lo, hi]); the sheep prior
#: comes from the ControlSpec fields in PRIOR_FIELDS.
PARAMETERS = (
    ('sheep_names', ['sheep1'], 'names of the sheep'),
    ('dog_names', ['dog1'], 'names of the dogs ([] = none)'),
    (
        'pose_topic',
        '/vicon/{name}/{name}',
        'pose topic template; {name} is replaced by a robot name',
    ),
    ('pose_type', 'PoseStamped', 'PoseStamped or TransformStamped'),
    ('estimate_rate', 100.0, 'frames per second given to the estimator [Hz]', 1.0, 1e4),
    ('pose_timeout', 0.5, 'no frame while a pose is older [s]', 1e-3, 60.0),
    ('report_period', 5.0, 'seconds between logged estimates', 0.1, 3600.0),
    (
        'velocity_frames',
        FRAMES,
        'frames of the velocity fit (odd): fewer follow a turning flock, more average more noise',
        5,
        1001,
    ),
)


class SheepEstimator(Node):
    """Poses in, the sheep model's estimate out (diagnostics and log)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sheep_estimator', **kwargs)
        p = declare_all(self, PARAMETERS)
        if not p['sheep_names'] or len(set(p['sheep_names'])) != len(p['sheep_names']):
            raise ValueError('parameter sheep_names must be non-empty, unique names')
        if len(set(p['dog_names'])) != len(p['dog_names']) or set(p['sheep_names']) & set(
            p['dog_names']
        ):
            raise ValueError('parameter dog_names must be unique and not sheep names')
        check_templates(p, len(p['sheep_names']) + len(p['dog_names']), 0)
        values = declare_spec(self, PRIOR_FIELDS)
        try:
            spec = ControlSpec(**values)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from None
        refuse_unknown(self)
        self.offset = spec.offset_distance
        self.sheep_robots = spec.sheep_mode == 'robot'
        try:  # the estimator says what a window must be
            self.estimator = SheepModelEstimator(
                len(p['sheep_names']),
                len(p['dog_names']),
                prior=spec.model,
                frames=p['velocity_frames'],
                max_speed=spec.sheep_max_speed,
            )
        except ValueError as exc:
            raise ValueError(f'parameter velocity_frames: {exc}') from None
        self.sheep = PoseTracker(
            self, p['sheep_names'], p['pose_topic'], p['pose_type'], self.sheep_robots
        )
        self.dogs = PoseTracker(self, p['dog_names'], p['pose_topic'], p['pose_type'], True)
        self.params = p
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.frames = 0
        self.ticks = 0
        self._last_report = None
        self.timer = self.create_timer(1.0 / p['estimate_rate'], self.tick)
        self.get_logger().info(
            f'estimating the model of {len(p["sheep_names"])} sheep near '
            f'{len(p["dog_names"])} dogs at {p["estimate_rate"]:g} Hz'
        )

    def tick(self) -> None:
        """Give the estimator one frame when every pose is fresh; report when due."""
        now = self.get_clock().now().nanoseconds * 1e-9
        timeout = self.params['pose_timeout']
        stale = self.sheep.stale(timeout) + self.dogs.stale(timeout)
        if not stale:
            sheep = self.sheep.poses()
            sheep_xy = offset_points(sheep, self.offset) if self.sheep_robots else sheep[:, :2]
            dog_xy = offset_points(self.dogs.poses(), self.offset)
            self.frames += self.estimator.update(now, sheep_xy, dog_xy)
        self.ticks += 1
        if self.ticks % max(1, int(self.params['estimate_rate'])) == 0:
            self._diagnose(stale)
        if self._last_report is None:
            self._last_report = now
        elif now - self._last_report >= self.params['report_period']:
            self._last_report = now
            self.get_logger().info(self.summary())

    def summary(self) -> str:
        """One line: the estimate with its standard deviations."""
        r = self.estimator.report()
        undetermined = [
            k.split('.', 1)[1] for k, v in r.items() if k.startswith('determined.') and not v
        ]
        return (
            f'estimate after {r["samples"]} samples: k_s {r["k_s"]:.4g}, k_g {r["k_g"]:.4g}, '
            f'k_d {r["k_d"]:.4g}, r_s {r["r_s"]:.4g}, goal ({r["goal_x"]:.3f}, '
            f'{r["goal_y"]:.3f})'
            + (
                f'; not yet determined: {", ".join(undetermined)}'
                if undetermined
                else '; every parameter determined'
            )
        )

    def _diagnose(self, stale) -> None:
        values = diagnostic_values(self.estimator.report())
        values.update(frames=self.frames, dropped_poses=self.sheep.dropped + self.dogs.dropped)
        level = DiagnosticStatus.WARN if stale else DiagnosticStatus.OK
        message = f'stale poses: {stale}' if stale else 'estimating'
        self.diag_pub.publish(
            diagnostic(
                f'herding_ros: {self.get_fully_qualified_name()}',
                level,
                message,
                values,
                self.get_clock().now().to_msg(),
            )
        )

    def on_shutdown(self) -> None:
        """The final estimate, in the log."""
        self.get_logger().info('final ' + self.summary())


def main(args=None) -> int:
    """Run the node until Ctrl-C or SIGTERM; the final estimate is logged."""
    return run_node(SheepEstimator, 'sheep_estimator', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
