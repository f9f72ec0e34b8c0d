"""dog_controller: Vicon poses -> offset points -> CBF-QP -> (v, omega) -> Twist per dog.

Safety: a malformed or non-finite pose is dropped (logged, throttled); while any
pose the controller needs is older than ``pose_timeout`` every dog gets a zero
Twist; a failed QP gives the core's zero fallback and an ERROR diagnostic; on
shutdown (SIGINT) every dog gets a final zero Twist.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections import Counter

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from herding_ros.control.registry import (
    ControlSpec,
    build_controller,
    kind,
    make_policy,
    spec_fields,
)
from herding_ros.core.barriers import check_bounds
from herding_ros.core.design import check_design, intrusions
from herding_ros.core.limits import GEOFENCE_CLEARANCE, geofence
from herding_ros.core.row_modifiers import BodyRows
from herding_ros.core.unicycle import body_offsets, offset_point_command, offset_points
from herding_ros.nodes.messages import (
    COMMANDS,
    ROBOT_LIMITS,
    SWITCH,
    TOPICS,
    Commands,
    LogThrottle,
    MarkerBoard,
    check_range,
    check_templates,
    declare,
    declare_all,
    diagnostic,
    diagnostic_values,
    refuse_unknown,
)
from herding_ros.nodes.parameters import (
    NESTED,
    PARAMETER_NAMES,
    declare_spec,
    field_value,
    nested_value,
    parameter_table,
)
from herding_ros.nodes.pose_tracker import PoseTracker
from herding_ros.nodes.runner import run_node
from herding_ros.nodes.team_link import TEAM, TeamLink, controlled_indices

#: Markers are for eyes: a few frames a second, whatever the control rate (Hz).
MARKER_RATE = 5.0
#: Node parameters that may change while the node runs, with their admissible ranges.
#: The pose filter's speed limit: a pose implying faster motion is not believed.
MAX_POSE_SPEED = (
    'max_pose_speed',
    5.0,
    'a pose implying faster motion is dropped as implausible [m/s] (so are poses more than '
    '1 m off the arena)',
    1e-3,
    1e3,
)
LIVE = {name: (lo, hi) for name, _, _, lo, hi in (*ROBOT_LIMITS, MAX_POSE_SPEED)}
#: Safety limits a live change may only tighten (lower than at start-up): anyone on the
#: domain can set parameters, and loosening one must need someone at the robot's side.
TIGHTEN_ONLY = ('max_linear_speed', 'max_angular_speed', 'pose_timeout')
#: ControlSpec fields that may change live under their own name (``adaptive`` is the
#: read-only ``estimate_model``: nodes/parameters.py).
SPEC_NAMES = {f.name for f in spec_fields()} - set(PARAMETER_NAMES)
#: ControlSpec fields that shape the compiled controller: read-only while running.
READ_ONLY_SPEC = (
    'controller',
    'collision',
    'collision_radius',
    'dog_separation',
    'dog_max_speed',
    'sheep_mode',
    'capped_model',
    'arena',
    'walls',
    'wall_margin',
    'adaptive_window',
    'robot_radius',
)
#: At most this many robots of each kind (names are read once, at start-up).
MAX_ROBOTS = 100
#: A live control_rate is refused when a tick's measured compute time would fill more
#: than this share of the new period (the rest is for the executor, poses, markers).
MAX_LOAD = 0.5
#: PracticalSettings fields compiled into the QP.
COMPILED_PRACTICAL = ('collision_form', 'slack_penalty')


def plausible_bounds(arena_bounds, arena):
    """Where a pose may be: ``arena_bounds``, else the arena widened by 1 m, else anywhere."""
    if arena_bounds:
        return check_bounds('parameter arena_bounds', arena_bounds)
    if arena is None:
        return None
    return (arena[0] - 1.0, arena[1] + 1.0, arena[2] - 1.0, arena[3] + 1.0)


class DogController(Node):
    """The herding controller node; parameters are documented in README.md."""

    def __init__(self, **kwargs) -> None:
        super().__init__('dog_controller', **kwargs)
        self.log = LogThrottle(self)
        p = self._declare_parameters()
        self.params = p
        spec = self.spec
        if not spec.zones and not spec.pens:
            raise ValueError('give at least one keep-out zone (zones) or keep-in pen (pens)')
        self.zones, self.pens = spec.zones, spec.pens
        self.controller = build_controller(spec, len(p['sheep_names']), len(p['dog_names']))
        mismatch = speed_cap_mismatch(p['max_linear_speed'], spec.dog_max_speed)
        if mismatch:
            self.get_logger().warning(mismatch)
        self.policy = None  # made at the first full set of poses ('auto' gains)
        # Sheep robots are seen at the point they steer (their offset point): need headings.
        self.sheep_robots = spec.sheep_mode == 'robot'
        self.sheep = self._tracker(p['sheep_names'], self.sheep_robots)
        self.dogs = self._tracker(p['dog_names'], True)
        # The dogs this process commands; a team kind also talks to its teammates.
        self.commands = Commands(
            self, p['cmd_vel_topic'], self.own_names, p['cmd_vel_type'], p['cmd_vel_frame_id']
        )
        self.team = None
        if kind(spec.controller).team is not None:
            self.team = TeamLink(
                self, p['dog_names'], self.members, p['team_topic'], p['team_timeout']
            )
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.marker_pub = self.create_publisher(MarkerArray, 'herding/markers', 10)
        self.board = self._board()
        self.ticks = 0
        self.failures = 0
        self.status_counts: Counter = Counter()
        self.plan_counts: Counter = Counter()
        self.overruns = 0
        self._last_tick_ns: int | None = None
        self._rate = 0.0
        self._last_level: int | None = None
        self.stale_ticks = 0
        self.geofenced = 0  # dog commands the geofence changed (diagnostics)
        self.last_result = None
        self.state = 'waiting for poses'  # what the markers and status say
        self._intruders: set = set()
        self._poses_seen = None  # the last full set, for markers when stopped
        self._estimator = None
        self._startup_limits = {name: p[name] for name in TIGHTEN_ONLY}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.enabled = p['start_enabled']
        self.enable_srv = self.create_service(SetBool, '~/enable', self._on_enable)
        self.status_srv = self.create_service(Trigger, '~/status', self._on_status)
        self._last_diagnostic = ('', '')
        self._tick_cost = 0.0  # smoothed compute time of a tick [s]
        self.timer = self.create_timer(1.0 / spec.control_rate, self.tick)
        compiled = getattr(self.controller, 'compiled', None)
        self.get_logger().info(
            f'herding {len(p["sheep_names"])} sheep with {len(p["dog_names"])} dogs at '
            f'{spec.control_rate:g} Hz, controller={spec.controller}, zones={self.zones}, '
            f'pens={self.pens}, compiled={compiled}'
        )

    def _tracker(self, names: list[str], headings: bool) -> PoseTracker:
        """The pose subscriptions of these robots (``headings``: seen at their offset point)."""
        p = self.params
        bounds = plausible_bounds(p['arena_bounds'], self.spec.arena)
        return PoseTracker(
            self,
            names,
            p['pose_topic'],
            p['pose_type'],
            headings,
            p['max_pose_speed'],
            bounds,
            p['pose_timeout'],
        )

    def _declare_parameters(self) -> dict:
        """The node's own parameters, then one per ControlSpec field (nodes/parameters.py)."""
        d = {}
        d['sheep_names'] = declare(self, 'sheep_names', ['sheep1'], 'names of the sheep robots')
        d['dog_names'] = declare(self, 'dog_names', ['dog1'], 'names of the dog robots')
        d.update(declare_all(self, TOPICS + COMMANDS + SWITCH))
        d.update(declare_all(self, ROBOT_LIMITS))
        d['arena_bounds'] = declare(
            self,
            'arena_bounds',
            [],
            'poses outside [xmin, xmax, ymin, ymax] are dropped as '
            'implausible ([] = the arena widened by 1 m, if any)',
        )
        d.update(declare_all(self, (MAX_POSE_SPEED,)))
        d.update(declare_all(self, TEAM))
        for key in ('sheep_names', 'dog_names'):
            if not d[key] or len(set(d[key])) != len(d[key]) or not all(d[key]):
                raise ValueError(f'parameter {key} must be non-empty, unique names')
            if len(d[key]) > MAX_ROBOTS:
                raise ValueError(f'parameter {key} holds {len(d[key])} names: at most {MAX_ROBOTS}')
        if set(d['sheep_names']) & set(d['dog_names']):
            raise ValueError('a robot cannot be both a sheep and a dog')
        check_templates(d, len(d['sheep_names']) + len(d['dog_names']), len(d['dog_names']))
        self.members = controlled_indices(d['dog_names'], d['controlled_dogs'])
        self.own_names = [d['dog_names'][k] for k in self.members]
        values = declare_spec(self)
        try:
            self.spec = ControlSpec(**values)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from None
        refuse_unknown(self)
        return d

    def _on_set_parameters(self, params):
        """Live changes take effect at the next tick, validated as at start-up, or are refused
        with the reason (never accepted and ignored).

        Robot limits and timeouts apply directly.  Controller parameters make a new
        ControlSpec; gains, goal, zones and pens (same counts), p1/p2/gamma, the control
        rate and the practical settings that are not compiled into the QP are applied by
        reconfiguring the same compiled controller; what shapes it (kind, collision rows,
        speed cap, walls, counts) and the node's names and topics are read-only.
        """
        result = SetParametersResult(successful=True)
        live, spec_changes = {}, {}
        try:
            for param in params:
                name, value = param.name, param.value
                if name in LIVE:
                    live[name] = self._live_value(name, value)
                elif name.split('.', 1)[0] in NESTED and '.' in name:
                    group, key = name.split('.', 1)
                    spec_changes.setdefault(group, {})[key] = nested_value(group, key, value)
                elif name in SPEC_NAMES:
                    spec_changes[name] = field_value(name, value)
                else:
                    raise ValueError(
                        f'{name} is read-only while the node runs (names, topics '
                        'and counts are fixed); restart the node to change it'
                    )
            spec = self._changed_spec(spec_changes) if spec_changes else None
            if spec is not None:
                self._check_rate(spec.control_rate)
        except ValueError as exc:
            result.successful = False
            result.reason = str(exc)
            return result
        self._apply(live, spec)
        for param in params:
            self.get_logger().info(f'{param.name} is now {param.value!r}')
        return result

    def _live_value(self, name: str, value) -> float:
        """A robot limit or timeout in its range that never loosens the start-up limit."""
        lo, hi = LIVE[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'parameter {name} must be a number, got {value!r}')
        v = check_range(name, float(value), lo, hi)
        start = self._startup_limits.get(name)
        if start is not None and v > start:
            raise ValueError(
                f'{name} {v:g} would loosen the limit set at start-up ({start:g}); live '
                'changes may only tighten it: restart the node to raise it'
            )
        return v

    def _apply(self, live: dict, spec: ControlSpec | None) -> None:
        """Take validated changes: limits now, a new spec at the next tick."""
        self.params.update(live)
        if 'max_pose_speed' in live:
            self.sheep.max_speed = self.dogs.max_speed = live['max_pose_speed']
        if 'pose_timeout' in live:
            self.sheep.max_age = self.dogs.max_age = live['pose_timeout']
        if spec is None:
            return
        rate_changed = spec.control_rate != self.spec.control_rate
        self.spec, self.zones, self.pens = spec, spec.zones, spec.pens
        self.board = self._board()
        self._estimator = getattr(self.policy, 'estimator', None)  # what was learnt
        self.policy = None  # remade at the next tick, same controller
        if rate_changed:
            self.timer.cancel()
            self.timer = self.create_timer(1.0 / spec.control_rate, self.tick)

    def _check_rate(self, rate: float) -> None:
        """A faster control_rate only if a tick, as measured here, leaves the loop room."""
        load = rate * self._tick_cost
        if rate > self.spec.control_rate and load > MAX_LOAD:
            raise ValueError(
                f'control_rate {rate:g} Hz: a tick takes {self._tick_cost * 1e3:.1f}'
                f' ms here, {100 * load:.0f} % of that period (at most '
                f'{100 * MAX_LOAD:.0f} %); at most {MAX_LOAD / self._tick_cost:.0f} Hz'
            )

    def _changed_spec(self, changes: dict) -> ControlSpec:
        """The ControlSpec with ``changes``; ValueError when invalid or not changeable live."""
        values = {f.name: getattr(self.spec, f.name) for f in spec_fields()}
        practical = (
            dict(dataclasses.asdict(self.spec.settings))
            if self.spec.settings
            else dict(self.spec.practical)
        )
        practical.update(changes.pop('practical', {}))
        predictive = {**self.spec.predictive, **changes.pop('predictive', {})}
        values.update(changes, practical=practical, predictive=predictive)
        try:
            spec = ControlSpec(**values)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from None
        for name in READ_ONLY_SPEC:
            if getattr(spec, name) != getattr(self.spec, name):
                raise ValueError(
                    f'{name} cannot change while running (it shapes the compiled '
                    'controller); restart the node with the new value'
                )
        if spec.models_sheep_cap != self.spec.models_sheep_cap:
            raise ValueError(
                'sheep_max_speed cannot turn on or off while running with '
                'capped_model (the cap is compiled into the rows); restart the '
                'node with the new value'
            )
        for name in ('zones', 'pens'):
            if len(getattr(spec, name)) != len(getattr(self.spec, name)):
                raise ValueError(
                    f'{name} must keep its count ({len(getattr(self.spec, name))}) '
                    'while running; restart the node to change it'
                )
        old, new = self.spec.settings, spec.settings
        for name in COMPILED_PRACTICAL:
            if old is not None and getattr(old, name) != getattr(new, name):
                raise ValueError(f'practical.{name} is compiled into the QP; restart the node')
        return spec

    def _on_enable(self, request, response):
        """``~/enable`` (std_srvs/SetBool): false stops every dog each tick until true."""
        changed = bool(request.data) != self.enabled
        self.enabled = bool(request.data)
        if not self.enabled:
            self.publish_zero()  # stop now, not at the next tick
        response.success = True
        response.message = 'enabled' if self.enabled else 'disabled: every dog stopped'
        if changed:
            self.get_logger().warning(f'dog_controller {response.message} (~/enable)')
            self._diagnose(
                DiagnosticStatus.OK if self.enabled else DiagnosticStatus.WARN,
                response.message,
                {'enabled': self.enabled},
            )
        return response

    def status(self) -> dict:
        """What ``herding_ctl status`` prints: state, controller, rate, poses, diagnostic."""
        stale = self._stale()
        return {
            'node': self.get_fully_qualified_name(),
            'kind': 'dog_controller',
            'enabled': self.enabled,
            'state': self.state,
            'controller': self.spec.controller,
            'control_rate_hz': self.spec.control_rate,
            'loop_rate_hz': round(self._rate, 1),
            'overruns': self.overruns,
            'stale_poses': stale,
            'rejected_poses': {**self.sheep.rejected, **self.dogs.rejected},
            'qp_failures': self.failures,
            'geofenced_commands': self.geofenced,
            'last_diagnostic': ' '.join(self._last_diagnostic).strip(),
            'commands': self.own_names,
            'lost_teammates': [] if self.team is None else self.team.lost_names(),
        }

    def _on_status(self, request, response):
        """``~/status`` (std_srvs/Trigger): ``status()`` as JSON in the message."""
        response.success = True
        response.message = json.dumps(self.status())
        return response

    # -- control loop ------------------------------------------------------------------
    def tick(self) -> None:
        """One control period; always publishes one command per dog."""
        start = time.perf_counter()  # the CPU's time, whatever the clock
        try:
            self._tick()
        finally:
            cost = time.perf_counter() - start
            self._tick_cost = cost if not self._tick_cost else 0.95 * self._tick_cost + 0.05 * cost

    def _tick(self) -> None:
        """Stopped (disabled, stale poses), or poses -> policy -> checked commands."""
        self.ticks += 1
        self._measure_loop()
        if not self.enabled:
            self._stop_disabled()
        elif self._poses_fresh():
            out, poses = self._control()
            if out is not None:
                self._send(out, *poses)
        self._publish_markers()

    def _stale(self) -> list[str]:
        timeout = self.params['pose_timeout']
        return self.sheep.stale(timeout) + self.dogs.stale(timeout)

    def _stop_disabled(self) -> None:
        self.publish_zero()
        self.state = 'DISABLED: every dog stopped'
        if not self._stale():
            self._read_poses()  # drawn while stopped
        if self.ticks % max(1, int(self.spec.control_rate)) == 0:
            self._diagnose(DiagnosticStatus.WARN, 'disabled: every dog stopped', {'enabled': False})

    def _poses_fresh(self) -> bool:
        """True when every pose is fresh; otherwise every dog is stopped, and why is said."""
        if self.ticks % max(1, int(self.spec.control_rate)) == 1:  # once a second
            self.sheep.refresh_publishers()
            self.dogs.refresh_publishers()
        stale = self._stale()
        if not stale:
            return True
        self.stale_ticks += 1
        self.status_counts['stale'] += 1
        self.log('warning', f'stale or missing poses {stale}: dogs stopped', 'stale')
        self.publish_zero()
        self._diagnose_due(DiagnosticStatus.WARN, f'stale poses: {stale}', {})
        self.state = f'STALE POSES {stale}: dogs stopped'
        return False

    def _control(self):
        """(this tick's ControlResult, (dog points, dog poses)); (None, None) when the policy
        gave no command, after stopping every dog and saying why."""
        sheep_poses, sheep_xy, dog_poses, dog_xy = self._read_poses()
        self._report_intrusions(sheep_xy)
        try:
            if self.policy is None:
                self._start_policy(sheep_xy, dog_xy)
            bodies = None if self.controller is None else self.controller.find(BodyRows)
            if bodies is not None:  # where the bodies are
                d = self.spec.offset_distance
                bodies.place(
                    body_offsets(sheep_poses, d if self.sheep_robots else 0.0),
                    body_offsets(dog_poses, d),
                )
            if self.spec.adaptive:
                self.policy.observe(self.get_clock().now().nanoseconds * 1e-9, sheep_xy, dog_xy)
            if self.team is not None:
                self.team.update(self.policy)
            return self.policy(sheep_xy, dog_xy), (dog_xy, dog_poses)
        except ValueError as exc:  # includes coincident agents
            self.failures += 1
            self.log('error', f'no command this tick: {exc}', 'no_command')
            self.publish_zero()
            self._diagnose_due(DiagnosticStatus.ERROR, str(exc), {})
            self.state = f'NO COMMAND: {exc}'
            return None, None

    def _checked(self, out) -> np.ndarray:
        """The result's velocities, zero if it gave no certified answer; counted, logged."""
        self.status_counts[out.status] += 1
        if out.plan_status:
            self.plan_counts[out.plan_status] += 1
            if out.plan_status != 'planned':
                self.log(
                    'warning',
                    f"plan {out.plan_status}: the previous plan's next step was used",
                    'plan',
                )
        u = np.asarray(out.u, dtype=float)
        if not out.ok or not np.isfinite(u).all():
            self.failures += 1
            self.log('error', f'QP {out.status}: every dog stopped this tick', 'qp_failed')
            return np.zeros_like(u)
        if out.status in ('relaxed', 'collision_only'):
            self.log('warning', f'QP {out.status}: the hard rows could not all hold', 'qp_relaxed')
        return u

    def _send(self, out, dog_xy: np.ndarray, dog_poses: np.ndarray) -> None:
        """The geofence (the last check: no dog is sent off the table, whatever the
        controller said), the offset-point map, one command per dog, the diagnostic."""
        p = self.params
        u, fenced = geofence(
            self._checked(out),
            dog_xy,
            dog_poses,
            self.spec.arena,
            self.spec.wall_margin,
            self.spec.robot_radius + GEOFENCE_CLEARANCE,
        )
        self.geofenced += int(fenced.sum())
        if self.team is not None:
            self.team.publish(u)
        for j, k in enumerate(self.members):
            v, w = offset_point_command(
                u[k],
                dog_poses[k, 2],
                self.spec.offset_distance,
                p['max_linear_speed'],
                p['max_angular_speed'],
            )
            self.commands.send(j, v, w)
        self.last_result = out
        relaxed = out.status in ('relaxed', 'collision_only')
        level = (
            DiagnosticStatus.ERROR
            if not out.ok
            else DiagnosticStatus.WARN
            if relaxed
            else DiagnosticStatus.OK
        )
        self._diagnose_due(level, out.status, lambda: self._tick_values(out))
        self.state = f'{self.spec.controller}: {out.status}' + (
            f', expelling {len(self._intruders)} sheep' if self._intruders else ''
        )

    def _tick_values(self, out) -> dict:
        """The diagnostic's values of a commanded tick."""
        plan = (
            {
                'plan_status': out.plan_status,
                'plan_status_counts': dict(self.plan_counts),
                'collision_gain': f'{out.collision_gain:.3g}',
            }
            if out.plan_status
            else {}
        )
        return {
            'qp_status': out.status,
            'solve_time_us': f'{out.solve_time * 1e6:.1f}',
            'min_barrier': f'{out.min_barrier:.6g}',
            'max_slack': f'{out.max_slack:.6g}',
            'qp_failures': self.failures,
            'geofenced_commands': self.geofenced,
            'dropped_poses': self.sheep.dropped + self.dogs.dropped,
            'implausible_poses': self.sheep.implausible + self.dogs.implausible,
            **plan,
            'intruding_sheep': len(self._intruders),
            **self._estimate_values(),
        }

    def _estimate_values(self) -> dict:
        """The sheep-model estimate, its uncertainty and margin (estimate_model only)."""
        estimator = getattr(self.policy, 'estimator', None)
        if estimator is None:
            return {}
        values = diagnostic_values(estimator.report(), 'estimate.')
        values['estimate.margin_m'] = f'{self.policy.margin:.4f}'
        return values

    def _read_poses(self) -> tuple:
        """(sheep poses, sheep points, dog poses, dog points) now, kept for the markers."""
        sheep_poses = self.sheep.poses()
        sheep_xy = (
            offset_points(sheep_poses, self.spec.offset_distance)
            if self.sheep_robots
            else sheep_poses[:, :2]
        )
        dog_poses = self.dogs.poses()
        dog_xy = offset_points(dog_poses, self.spec.offset_distance)
        self._poses_seen = (sheep_poses, sheep_xy, dog_poses, dog_xy)
        return self._poses_seen

    def _report_intrusions(self, sheep_xy) -> None:
        """Say which sheep are on the wrong side of which disc when that changes: the
        dogs then drive them out first (a late enable, a breach, a start inside)."""
        found = intrusions(self.zones, self.pens, sheep_xy)
        now = {(i, disc) for i, disc, _ in found}
        names = self.params['sheep_names']
        for i, disc, depth in found:
            if (i, disc) not in self._intruders:
                side = 'inside' if disc.startswith('zone') else 'outside'
                self.get_logger().warning(
                    f'{names[i]} is {depth:.2f} m {side} {disc}: the dogs drive it out'
                )
        if self._intruders and not now:
            self.get_logger().info('every sheep is on the right side again')
        self._intruders = now

    def _board(self) -> MarkerBoard:
        return MarkerBoard(
            self.zones,
            self.pens,
            {'sheep': self.params['sheep_names'], 'dog': self.params['dog_names']},
            self.params['frame_id'],
        )

    def _publish_markers(self) -> None:
        """Zones, pens and the state always (from the start, before any pose); robots
        at their last full set of poses, also while stopped.

        One frame every 1 / MARKER_RATE s, spread over the ticks in between (the name
        labels in parts), so that drawing never delays a tick by a burst.
        """
        period = max(1, int(self.spec.control_rate / MARKER_RATE))
        part = self.ticks % period
        poses = None
        if self._poses_seen is not None:
            sheep_poses, sheep_xy, dog_poses, dog_xy = self._poses_seen
            sheep = np.array(sheep_poses, dtype=float)
            if not self.sheep_robots:
                sheep[:, 2] = np.nan  # virtual sheep have no heading
            poses = {'sheep': (sheep, sheep_xy), 'dog': (dog_poses, dog_xy)}
        frame = self.board.frame(self.get_clock().now().to_msg(), poses, (part, period), self.state)
        if frame.markers:
            self.marker_pub.publish(frame)

    def _start_policy(self, sheep_xy, dog_xy) -> None:
        """The policy, once every pose is known: 'auto' gains come from this state."""
        members = self.members if self.team is not None else None
        self.policy = make_policy(self.spec, sheep_xy, dog_xy, self.controller, members)
        planner = getattr(getattr(self.policy, 'inner', self.policy), 'planner', None)
        if planner is not None and not self.get_parameter('use_sim_time').value:
            planner.clock = time.perf_counter  # the time budget is real on a live table
        old = self._estimator
        if (
            self.spec.adaptive
            and old is not None
            and old.prior == self.spec.model
            and old.max_speed == self.policy.estimator.max_speed
        ):
            self.policy.estimator = old  # a live change keeps what was learnt
        if self.controller is None:
            return
        if 'auto' in (self.spec.p1, self.spec.p2):
            self.get_logger().info(
                f'chose p1 = {self.controller.p1:.3f}, '
                f'p2 = {self.controller.p2:.3f} from the initial poses'
            )
        report = check_design(self.controller, sheep_xy, dog_xy)
        for v in report.violations:
            self.get_logger().warning(f'design check at the first full set of poses: {v}')

    def _measure_loop(self) -> None:
        """Loop rate (smoothed) and overruns: a tick later than 1.5 periods after the last."""
        now = self.get_clock().now().nanoseconds
        if self._last_tick_ns is not None and now > self._last_tick_ns:
            period = (now - self._last_tick_ns) * 1e-9
            if period > 1.5 / self.spec.control_rate:
                self.overruns += 1
                self.log(
                    'warning',
                    f'control loop overrun: {period * 1e3:.1f} ms between '
                    f'ticks (period {1e3 / self.spec.control_rate:.1f} ms)',
                    'overrun',
                    period=5.0,
                )
            self._rate = 1.0 / period if not self._rate else 0.9 * self._rate + 0.1 / period
        self._last_tick_ns = now

    def _diagnose_due(self, level: int, message: str, values) -> None:
        """_diagnose at 1 Hz and whenever the level changes (``values``: a dict or a
        callable making one, so a tick that publishes nothing builds nothing)."""
        if self.ticks % max(1, int(self.spec.control_rate)) == 0 or level != self._last_level:
            self._diagnose(level, message, values() if callable(values) else values)

    def _diagnose(self, level: int, message: str, values: dict) -> None:
        """One status of this node: the tick's values plus the node's state, every time."""
        self._last_level = level
        number = level[0] if isinstance(level, bytes) else int(level)  # a byte in the message
        self._last_diagnostic = ({0: 'OK', 1: 'WARN', 2: 'ERROR'}.get(number, str(number)), message)
        values = dict(values)
        values.update(
            enabled=self.enabled,
            loop_rate_hz=f'{self._rate:.1f}',
            overruns=self.overruns,
            qp_status_counts=dict(self.status_counts),
        )
        for tracker in (self.sheep, self.dogs):
            for name, age in tracker.ages().items():
                values[f'pose_age_s.{name}'] = 'never' if age is None else f'{age:.3f}'
                values[f'rejected_poses.{name}'] = tracker.rejected[name]
        self.diag_pub.publish(
            diagnostic(
                f'herding_ros: {self.get_fully_qualified_name()}',
                level,
                message,
                values,
                self.get_clock().now().to_msg(),
            )
        )

    def publish_zero(self) -> None:
        """Zero command to every dog."""
        self.commands.zero()

    def on_shutdown(self) -> None:
        """Final commands before the process exits: stop every dog.

        The process exits right after this, so wait (briefly) until every robot's
        reliable subscription has acknowledged the zero: otherwise the last message
        can die with the publisher and a robot keeps its last non-zero command.
        """
        self.publish_zero()
        self._acked = self.commands.wait_acked(0.5)

    def stop_summary(self) -> str:
        """Which dogs got their final zero (acknowledged by their subscribers)."""
        names = self.own_names
        acked = getattr(self, '_acked', [False] * len(names))
        missed = [n for n, ok in zip(names, acked) if not ok]
        return f'final zero Twist sent to {", ".join(names)}' + (
            f' (not acknowledged by {", ".join(missed)}: no subscriber)'
            if missed
            else ', every one acknowledged'
        )


def main(args=None) -> int:
    """Run the node; Ctrl-C sends every dog a zero Twist and exits 0."""
    return run_node(DogController, 'dog_controller', args, parameter_table)


def speed_cap_mismatch(max_linear_speed: float, dog_max_speed: float | None) -> str | None:
    """The warning for a robot limit below the controller's cap, or None."""
    if dog_max_speed is None or max_linear_speed >= dog_max_speed:
        return None
    return (
        f'max_linear_speed {max_linear_speed:g} m/s is below dog_max_speed '
        f'{dog_max_speed:g} m/s: the robots cannot drive what the controller plans with '
        '(its rows assume the cap is reachable); lower dog_max_speed to match'
    )


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
