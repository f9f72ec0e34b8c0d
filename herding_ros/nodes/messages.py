"""Conversions between ROS messages and the core's arrays, and shared node helpers.

Everything a node needs besides its own wiring lives here: pose messages in
both driver flavours (PoseStamped, TransformStamped), Twist out, parameter
declaration with descriptors, RViz markers and diagnostics.  No science.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TransformStamped, Twist, TwistStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

POSE_TYPES = {'PoseStamped': PoseStamped, 'TransformStamped': TransformStamped}


@dataclass
class Pose2D:
    """A planar pose from motion capture; ``theta`` is None when orientation was NaN.

    ``stamp_ns`` is the header stamp (0 when the sender left it empty)."""

    x: float
    y: float
    theta: float | None
    stamp_ns: int = 0


#: A quaternion whose norm is further than this from 1 is not an orientation (a bad
#: frame, or a sender that does not normalize): its heading is unusable.
QUATERNION_TOLERANCE = 0.05


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float | None:
    """Heading about z, or None when the quaternion is not finite or not of unit norm.

    The formula is the one for the normalized quaternion (numerator and denominator
    both scale with the squared norm), so a quaternion a little off unit norm gives
    its true heading, and one far from it is refused rather than misread.
    """
    q = (x, y, z, w)
    if not all(math.isfinite(v) for v in q):
        return None
    norm2 = sum(v * v for v in q)
    if abs(math.sqrt(norm2) - 1.0) > QUATERNION_TOLERANCE:
        return None
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def pose_from_msg(msg) -> Pose2D | None:
    """Pose2D from a PoseStamped or TransformStamped; None when the position is unusable."""
    try:
        if isinstance(msg, TransformStamped):
            p, q = msg.transform.translation, msg.transform.rotation
        else:
            p, q = msg.pose.position, msg.pose.orientation
        x, y = float(p.x), float(p.y)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    except (AttributeError, TypeError, ValueError):
        return None
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    return Pose2D(x, y, yaw_from_quaternion(q.x, q.y, q.z, q.w), max(int(stamp), 0))


def _cdr_string_end(data: bytes, offset: int, order: str) -> int:
    """Payload offset just past a CDR string whose length field is at (4-aligned) ``offset``."""
    offset = (offset + 3) & ~3
    (length,) = struct.unpack_from(order + 'I', data, 4 + offset)
    return offset + 4 + length


def pose_from_cdr(data: bytes, transform: bool = False) -> Pose2D | None:
    """Pose2D straight from a serialized PoseStamped (or TransformStamped) message.

    At 100 robots x 100 Hz, building the Python message objects is most of a pose's
    cost; the layout is fixed (header stamp, frame_id, [child_frame_id], then seven
    8-aligned doubles), so the numbers are read in place.  None when unusable.
    """
    try:
        order = '<' if data[1] == 1 else '>'  # CDR encapsulation: 1 little endian
        sec, nanosec = struct.unpack_from(order + 'iI', data, 4)  # header stamp
        end = _cdr_string_end(data, 8, order)  # header: stamp (8 bytes), frame_id
        if transform:
            end = _cdr_string_end(data, end, order)  # child_frame_id
        start = 4 + ((end + 7) & ~7)
        x, y, _, qx, qy, qz, qw = struct.unpack_from(order + '7d', data, start)
    except (IndexError, struct.error, TypeError):
        return None
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    return Pose2D(x, y, yaw_from_quaternion(qx, qy, qz, qw), max(sec * 1_000_000_000 + nanosec, 0))


def pose_msg(
    pose_type: str, x: float, y: float, theta: float, stamp, frame_id: str, child_frame_id: str = ''
):
    """A PoseStamped or TransformStamped at (x, y) with heading theta, z = 0."""
    half = 0.5 * theta
    if pose_type == 'TransformStamped':
        msg = TransformStamped()
        msg.child_frame_id = child_frame_id
        t, q = msg.transform.translation, msg.transform.rotation
    else:
        msg = PoseStamped()
        t, q = msg.pose.position, msg.pose.orientation
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    t.x, t.y, t.z = float(x), float(y), 0.0
    q.x, q.y, q.z, q.w = 0.0, 0.0, math.sin(half), math.cos(half)
    return msg


def twist(v: float = 0.0, w: float = 0.0) -> Twist:
    """Twist with linear.x = v and angular.z = omega (all else zero)."""
    msg = Twist()
    msg.linear.x, msg.angular.z = float(v), float(w)
    return msg


#: What a robot's velocity command may be: Twist (most drivers) or TwistStamped (Jazzy's
#: diff_drive_controller, whose use_stamped_vel defaults to true).
CMD_VEL_TYPES = {'Twist': Twist, 'TwistStamped': TwistStamped}


class Commands:
    """One velocity-command publisher per robot, of type Twist or TwistStamped.

    A stamped command carries the node's clock and ``frame_id`` (the robot's base
    frame, as diff_drive_controller expects).  Zero is one call, so every way a node
    stops sends the same message.
    """

    def __init__(
        self, node: Node, template: str, names, kind: str = 'Twist', frame_id: str = 'base_link'
    ) -> None:
        if kind not in CMD_VEL_TYPES:
            raise ValueError(f'parameter cmd_vel_type must be Twist or TwistStamped, got {kind!r}')
        self.node, self.stamped, self.frame_id = node, kind == 'TwistStamped', frame_id
        self.pubs = [
            node.create_publisher(CMD_VEL_TYPES[kind], topic_for(template, n), 10) for n in names
        ]

    def send(self, k: int, v: float = 0.0, w: float = 0.0) -> None:
        msg = twist(v, w)
        if self.stamped:
            stamped = TwistStamped()
            stamped.header.stamp = self.node.get_clock().now().to_msg()
            stamped.header.frame_id = self.frame_id
            stamped.twist = msg
            msg = stamped
        self.pubs[k].publish(msg)

    def zero(self) -> None:
        """A zero command to every robot."""
        for k in range(len(self.pubs)):
            self.send(k)

    def wait_acked(self, seconds: float) -> list[bool]:
        """Whether each robot's reliable subscribers acknowledged what was sent."""
        return [pub.wait_for_all_acked(Duration(seconds=seconds)) for pub in self.pubs]


#: Parameters several nodes share, each with its default in this one place: the topics
#: and frames of motion capture and of the robots' commands, and the start switch.
TOPICS = (
    ('pose_topic', '/vicon/{name}/{name}', 'pose topic template; {name} is a robot name'),
    (
        'pose_type',
        'PoseStamped',
        'PoseStamped (ros2-vicon-receiver) or TransformStamped (vicon_bridge)',
    ),
    ('frame_id', 'map', 'frame of the poses and markers (ros2-vicon-receiver: map)'),
)
COMMANDS = (
    ('cmd_vel_topic', '/{name}/cmd_vel', 'velocity command topic template for each robot'),
    ('cmd_vel_type', 'Twist', "Twist, or TwistStamped (Jazzy's diff_drive_controller)"),
    ('cmd_vel_frame_id', 'base_link', "a TwistStamped command's header.frame_id"),
)
SWITCH = (
    (
        'start_enabled',
        True,
        'act from the start (false: the robots are held still until '
        '~/enable is called with true; recommended on hardware)',
    ),
)


#: The robot-side limits of every node that commands robots (dog_controller, and
#: sheep_simulator in robot mode), and the pose age past which those robots stop.
ROBOT_LIMITS = (
    ('max_linear_speed', 0.5, "the robot's cap on |v| of every command [m/s]", 1e-3, 10.0),
    ('max_angular_speed', 4.0, "the robot's cap on |omega| of every command [rad/s]", 1e-3, 100.0),
    ('pose_timeout', 0.5, 'zero commands when a pose is older than this [s]', 1e-3, 60.0),
)


def declare_all(node: Node, rows) -> dict:
    """``declare`` for each (name, default, description[, lo, hi]) row; name -> value.
    A pose_type outside POSE_TYPES is refused here, for every node that reads poses."""
    values = {row[0]: declare(node, *row) for row in rows}
    if 'pose_type' in values and values['pose_type'] not in POSE_TYPES:
        raise ValueError(
            f'parameter pose_type must be PoseStamped or TransformStamped, '
            f'got {values["pose_type"]!r}'
        )
    return values


def check_templates(params: dict, n_pose: int, n_cmd: int) -> None:
    """Refuse templates without ``{name}`` when several robots would share one topic."""
    for key, count in (('pose_topic', n_pose), ('cmd_vel_topic', n_cmd)):
        template = params.get(key)
        if template is not None and count > 1 and '{name}' not in template:
            raise ValueError(
                f'parameter {key} {template!r} has no {{name}}: {count} robots '
                'would share one topic'
            )


def topic_for(template: str, name: str) -> str:
    """Expand '{name}' in a topic template, e.g. '/vicon/{name}/{name}'."""
    return template.replace('{name}', name)


# -- parameters --------------------------------------------------------------------
def declare(
    node: Node,
    name: str,
    default,
    description: str,
    lo: float | None = None,
    hi: float | None = None,
):
    """Declare a parameter with a descriptor; doubles also accept integer literals.

    ``-p control_rate:=20`` arrives as an integer; doubles are declared with dynamic
    typing and converted here, with the range checked by ``check_range``.
    """
    desc = ParameterDescriptor(description=description)
    if isinstance(default, (float, list)):
        desc.dynamic_typing = True
        if isinstance(default, float) and lo is not None and hi is not None:
            desc.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi))
            ]
    elif isinstance(default, int) and not isinstance(default, bool) and lo is not None:
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    try:
        node.declare_parameter(name, default, desc)
    except ParameterException as exc:  # e.g. outside the descriptor's range
        raise ValueError(f'parameter {name}: {exc}') from None
    value = node.get_parameter(name).value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'parameter {name} must be a number, got {value!r}')
        value = float(value)
    elif isinstance(default, list):
        strings = name.endswith('names') or any(isinstance(v, str) for v in default)
        value = _as_list(name, value, strings=strings)
    elif type(value) is not type(default):
        raise ValueError(
            f'parameter {name} must be of type {type(default).__name__}, got {value!r}'
        )
    return check_range(name, value, lo, hi)


class LogThrottle:
    """Throttled logging that is cheap when it stays silent.

    rclpy works out the caller's source line (about a millisecond) before its own
    throttle drops a message, so a warning throttled inside a 50 Hz loop still costs a
    millisecond per tick; here a message is dropped before rclpy sees it.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self._last: dict[str, float] = {}

    def __call__(self, level: str, text: str, key: str | None = None, period: float = 2.0) -> None:
        key = key or text
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < period:
            return
        self._last[key] = now
        logger = self.node.get_logger()
        # One call site per severity: rclpy refuses a site whose severity changes.
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)


def refuse_unknown(node: Node) -> None:
    """A ValueError naming every parameter given to ``node`` that it does not declare.

    ROS keeps overrides for undeclared names without a word, so ``max_linaer_speed``
    in a params file would leave the robot at the default cap; call this after the
    node has declared all of its parameters.
    """
    given = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(k for k in given if not node.has_parameter(k))
    if unknown:
        raise ValueError(
            f'unknown parameter(s) {unknown} for {node.get_name()}; see '
            'docs/nodes.md for the ones it has'
        )


def _as_list(name: str, value, strings: bool) -> list:
    """An array parameter as a list of str or float ([] arrives as a byte array)."""
    if value is None:
        return []
    if isinstance(value, (str, bytes, int, float, bool)) and not isinstance(value, bytes):
        raise ValueError(f'parameter {name} must be an array, got {value!r}')
    items = list(value)
    if strings:
        if not all(isinstance(v, str) for v in items):
            raise ValueError(f'parameter {name} must be an array of strings, got {value!r}')
        return items
    if any(isinstance(v, (str, bool)) for v in items):
        raise ValueError(f'parameter {name} must be an array of numbers, got {value!r}')
    return [float(v) for v in items]


def check_range(name: str, value, lo, hi):
    """Raise a ValueError naming the parameter when a number lies outside [lo, hi]."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ValueError(f'parameter {name} must be finite, got {value}')
        if lo is not None and value < lo:
            raise ValueError(f'parameter {name} must be >= {lo}, got {value}')
        if hi is not None and value > hi:
            raise ValueError(f'parameter {name} must be <= {hi}, got {value}')
    return value


def flat_points(name: str, values, count: int, width: int = 2) -> list[tuple]:
    """[x, y, ...] (or [x, y, theta, ...]) for ``count`` robots, checked."""
    values = [float(v) for v in values]
    if len(values) != count * width:
        raise ValueError(
            f'parameter {name} needs {count * width} numbers ({count} robots x '
            f'{width}), got {len(values)}'
        )
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'parameter {name} must be finite')
    return [tuple(values[i : i + width]) for i in range(0, len(values), width)]


# -- diagnostics and markers ---------------------------------------------------------
def diagnostic_values(values: dict, prefix: str = '') -> dict[str, str]:
    """Key/values for a diagnostic status: floats to 6 significant digits, keys prefixed."""
    return {prefix + k: (f'{v:.6g}' if isinstance(v, float) else str(v)) for k, v in values.items()}


def diagnostic(name: str, level, message: str, values: dict, stamp) -> DiagnosticArray:
    """A one-status DiagnosticArray with key/values as strings."""
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    level = level if isinstance(level, bytes) else bytes([level])
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id='herding_ros')
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr.status = [status]
    return arr


def _marker(ns: str, mid: int, kind: int, rgba, frame_id: str) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    return m


class MarkerBoard:
    """RViz markers built once and moved every frame (a Marker is costly to construct).

    Zones (green discs) and pens (green rings) always; per kind of robot one list of
    bodies at their centres, one of heading arrows (line segments), one of the
    controlled offset points, and a name label per robot; a text with the node's
    state (``DISABLED``, ``STALE POSES``, ...) above the first disc, so an operator
    looking at RViz sees why the dogs stand still.
    """

    COLOURS = {'sheep': (0.9, 0.1, 0.1, 1.0), 'dog': (0.1, 0.2, 0.9, 1.0)}

    def __init__(self, zones, pens, names: dict[str, list[str]], frame_id: str = 'map') -> None:
        self.static, mid = [], 0
        for ns, discs, alpha in (('zones', zones, 0.4), ('pens', pens, 0.15)):
            for x, y, r in discs:
                m = _marker(ns, mid, Marker.CYLINDER, (0.1, 0.7, 0.2, alpha), frame_id)
                m.pose.position.x, m.pose.position.y = float(x), float(y)
                m.scale.x = m.scale.y = 2.0 * r
                m.scale.z = 0.01
                self.static.append(m)
                mid += 1
        self.state = _marker('state', mid, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 0.2, 1.0), frame_id)
        x, y, r = next(iter([*zones, *pens]), (0.0, 0.0, 0.0))
        self.state.pose.position.x, self.state.pose.position.y = float(x), float(y) + r + 0.15
        self.state.pose.position.z = 0.3
        self.state.scale.z = 0.08
        mid += 1
        self.robots = {}
        for kind, robot_names in names.items():
            rgba = self.COLOURS[kind]
            body = _marker(
                'sheep' if kind == 'sheep' else 'dogs', mid, Marker.SPHERE_LIST, rgba, frame_id
            )
            body.scale.x = body.scale.y = 0.14
            body.scale.z = 0.05
            heading = _marker(f'{kind}_headings', mid + 1, Marker.LINE_LIST, rgba, frame_id)
            heading.scale.x = 0.02
            point = _marker(
                f'{kind}_points', mid + 2, Marker.SPHERE_LIST, (1.0, 0.8, 0.0, 1.0), frame_id
            )
            point.scale.x = point.scale.y = point.scale.z = 0.03
            labels = []
            for k, name in enumerate(robot_names):
                label = _marker(
                    f'{kind}_names',
                    mid + 3 + k,
                    Marker.TEXT_VIEW_FACING,
                    (1.0, 1.0, 1.0, 1.0),
                    frame_id,
                )
                label.scale.z = 0.06
                label.text = name
                labels.append(label)
            mid += 3 + len(robot_names)
            self.robots[kind] = (body, heading, point, labels)

    def frame(
        self, stamp, poses: dict | None = None, share: tuple[int, int] = (0, 1), state: str = ''
    ) -> MarkerArray:
        """The markers at ``stamp``; ``poses[kind] = (centres (k, 3) with theta or NaN,
        points (k, 2))``, or None before any pose (then only zones and pens).

        ``share = (j, n)``: part j of n.  Part 0 holds zones, pens, bodies, headings and
        points; the name labels (one Marker each, the costly part to serialize: 1.4 ms
        for 120 robots) go to the part of their index modulo n, so a node can spread
        one frame over the n ticks until the next instead of one burst.
        """
        j, n = share
        out = MarkerArray()
        if j == 0:
            for m in self.static:
                m.header.stamp = stamp
            out.markers = list(self.static)
            if state:
                self.state.text, self.state.header.stamp = state, stamp
                out.markers.append(self.state)
        for kind, (centres, points) in (poses or {}).items():
            body, heading, point, labels = self.robots[kind]
            if j == 0:
                out.markers += self._lists(stamp, body, heading, point, centres, points)
            for k in range(j, len(labels), n):
                x, y, _ = centres[k]
                label = labels[k]
                label.pose.position.x, label.pose.position.y = float(x), float(y)
                label.pose.position.z = 0.12
                label.header.stamp = stamp
                out.markers.append(label)
        return out

    @staticmethod
    def _lists(
        stamp, body: Marker, heading: Marker, point: Marker, centres, points
    ) -> list[Marker]:
        """Bodies, offset points and (where the heading is known) heading segments."""
        body.points = [Point(x=float(x), y=float(y)) for x, y, _ in centres]
        point.points = [Point(x=float(x), y=float(y)) for x, y in points]
        segments = []
        for x, y, th in centres:
            if math.isfinite(th):
                segments += [
                    Point(x=float(x), y=float(y)),
                    Point(x=float(x + 0.15 * math.cos(th)), y=float(y + 0.15 * math.sin(th))),
                ]
        heading.points = segments
        out = [body, point] + ([heading] if segments else [])
        for m in out:
            m.header.stamp = stamp
        return out
