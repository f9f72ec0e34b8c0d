"""Latest motion-capture pose of each named robot, with validity and age.

Shared by every node that reads Vicon: one sensor-data-QoS subscription per robot,
malformed or non-finite poses dropped and logged (throttled).

* A pose's time is its header stamp, so a replayed or delayed frame is as old as it
  is; arrival on this machine's ROS clock stands in only where the stamp is zero,
  runs backwards, or lies in the future (never later than now).  Keep the motion
  capture PC's clock synchronised (chrony): a clock far behind makes every pose stale,
  and the dogs stop.
* The jump test divides by the time between the frames' stamps and forgives the
  motion-capture noise (``JUMP_NOISE``): frames handled back to back are not a jump.
* A robot whose frames keep failing the jump test but agree with each other
  (``REANCHOR`` in a row) is re-anchored on them: one absurd pose cannot lock it out.
* A pose topic with more than one publisher (a stray mock_vicon, a replayed bag) is
  not used at all until it has one again (``refresh_publishers``): the robot counts
  as stale, with an ERROR naming the publishers.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from herding_ros.nodes.messages import POSE_TYPES, LogThrottle, Pose2D, pose_from_cdr, topic_for

#: Apparent motion this small is motion-capture noise, not a jump (m).
JUMP_NOISE = 0.01
#: Consecutive mutually consistent frames that re-anchor a robot after rejected jumps.
REANCHOR = 5


class PoseTracker:
    """Subscribes to ``topic_template`` for every name and keeps the newest valid pose."""

    def __init__(
        self,
        node: Node,
        names: list[str],
        topic_template: str,
        pose_type: str,
        need_heading: bool,
        max_speed: float | None = None,
        bounds=None,
        max_age: float | None = None,
    ) -> None:
        if pose_type not in POSE_TYPES:
            raise ValueError(f'pose_type must be one of {sorted(POSE_TYPES)}, got {pose_type!r}')
        self.node, self.names, self.need_heading = node, list(names), need_heading
        self.log = LogThrottle(node)
        self.latest: dict[str, tuple[Pose2D, int]] = {}  # pose, its time [ns]
        self._rejected_run = {n: deque(maxlen=REANCHOR) for n in self.names}
        self.contested: dict[str, list[str]] = {}  # name -> its publishers
        self.max_age = max_age  # stamps older than this [s]: stale on arrival
        self.dropped = 0
        self.implausible = 0
        self.rejected = {n: 0 for n in self.names}  # dropped + implausible, per robot
        self.max_speed = max_speed  # faster apparent motion: a bad frame, dropped
        self.bounds = bounds  # [xmin, xmax, ymin, ymax]; outside: dropped
        self.topics = {n: topic_for(topic_template, n) for n in self.names}
        transform = pose_type == 'TransformStamped'
        # Raw subscriptions: the pose is read from the serialized bytes (pose_from_cdr).
        self._subs = [
            node.create_subscription(
                POSE_TYPES[pose_type],
                self.topics[n],
                lambda data, n=n: self._on_pose(n, pose_from_cdr(data, transform)),
                qos_profile_sensor_data,
                raw=True,
            )
            for n in self.names
        ]

    def _on_pose(self, name: str, pose: Pose2D | None) -> None:
        if pose is None or (self.need_heading and pose.theta is None):
            self.dropped += 1
            self.rejected[name] += 1
            self.log(
                'warning',
                f'dropped a malformed or non-finite pose of {name} on {self.topics[name]}',
                f'bad_{name}',
            )
            return
        now = self.node.get_clock().now().nanoseconds
        when = self._time(name, pose, now)
        off = self._off_arena(pose)
        jump = None if off or name not in self.latest else self._jump(self.latest[name], pose, when)
        if jump and self._reanchored(name, pose, when):
            return
        reason = off or jump
        if reason:
            self.implausible += 1
            self.rejected[name] += 1
            self.log(
                'warning', f'dropped an implausible pose of {name}: {reason}', f'implausible_{name}'
            )
            return
        self._rejected_run[name].clear()
        self.latest[name] = (pose, when)

    def _time(self, name: str, pose: Pose2D, now: int) -> int:
        """The pose's time: its stamp, or its arrival where the stamp cannot be used (zero,
        or behind the last one).  A stamp older than ``max_age`` stays what it is, so a
        replayed frame is stale on arrival whatever came before it."""
        stamp, last = pose.stamp_ns, self.latest.get(name)
        if stamp <= 0:
            return now
        if self.max_age is not None and (now - stamp) * 1e-9 > self.max_age:
            return stamp
        if last is not None and stamp < last[1]:
            return now
        return min(stamp, now)

    def _off_arena(self, pose: Pose2D) -> str | None:
        if self.bounds is not None:
            xmin, xmax, ymin, ymax = self.bounds
            if not (xmin <= pose.x <= xmax and ymin <= pose.y <= ymax):
                return f'({pose.x:.3g}, {pose.y:.3g}) is off the arena'
        return None

    def _jump(self, last: tuple[Pose2D, int], pose: Pose2D, when: int) -> str | None:
        """Why ``pose`` cannot follow ``last`` (faster than ``max_speed``), or None."""
        if self.max_speed is None:
            return None
        before, then = last
        dt = max((when - then) * 1e-9, 1e-3)
        step = max(math.hypot(pose.x - before.x, pose.y - before.y) - JUMP_NOISE, 0.0)
        if step / dt > self.max_speed:
            return f'it moved at {step / dt:.3g} m/s (limit {self.max_speed:g})'
        return None

    def _reanchored(self, name: str, pose: Pose2D, when: int) -> bool:
        """Frames that fail the jump test but agree with each other, ``REANCHOR`` in a
        row, replace the anchor (the old one was the absurd pose)."""
        run = self._rejected_run[name]
        if run and self._jump(run[-1], pose, when):
            run.clear()
        run.append((pose, when))
        if len(run) < REANCHOR:
            return False
        self.latest[name] = (pose, when)
        run.clear()
        self.log(
            'warning',
            f're-anchored {name} on {REANCHOR} consistent frames at '
            f'({pose.x:.3g}, {pose.y:.3g}): its previous pose was the implausible one',
            f'reanchor_{name}',
        )
        return True

    def refresh_publishers(self) -> dict[str, list[str]]:
        """Count the publishers of every pose topic; a topic with more than one makes its
        robot unusable (``stale``) until it has one again.  Returns the contested ones."""
        contested = {}
        for n in self.names:
            infos = self.node.get_publishers_info_by_topic(self.topics[n])
            if len(infos) > 1:
                contested[n] = sorted(
                    f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos
                )
        for n, who in contested.items():
            if self.contested.get(n) != who:
                self.node.get_logger().error(
                    f'{len(who)} publishers on {self.topics[n]} ({", ".join(who)}): the pose '
                    f'of {n} is not used until only one is left'
                )
        self.contested = contested
        return contested

    def ages(self) -> dict[str, float | None]:
        """Seconds since each robot's newest valid pose arrived (None: never)."""
        now = self.node.get_clock().now().nanoseconds
        return {
            n: (now - self.latest[n][1]) * 1e-9 if n in self.latest else None for n in self.names
        }

    def stale(self, timeout: float) -> list[str]:
        """Names whose pose is missing or older than ``timeout`` seconds."""
        now = self.node.get_clock().now().nanoseconds
        return [
            n
            for n in self.names
            if n not in self.latest
            or n in self.contested
            or (now - self.latest[n][1]) * 1e-9 > timeout
        ]

    def poses(self, names: list[str] | None = None) -> np.ndarray:
        """(k, 3) array of x, y, theta (theta 0 where unknown) for ``names`` (default all)."""
        out = []
        for n in names or self.names:
            p = self.latest[n][0]
            out.append((p.x, p.y, 0.0 if p.theta is None else p.theta))
        return np.array(out, dtype=float).reshape(-1, 3)
