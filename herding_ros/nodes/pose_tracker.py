"""Latest motion-capture pose of each named robot, with validity and age.

Shared by every node that reads Vicon: one sensor-data-QoS subscription per robot,
malformed or non-finite poses dropped and logged (throttled), ages measured from
arrival on this machine's ROS clock (robust to a mocap PC whose clock is skewed).
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from herding_ros.nodes.messages import (POSE_TYPES, LogThrottle, Pose2D, pose_from_cdr,
                                        topic_for)


class PoseTracker:
    """Subscribes to ``topic_template`` for every name and keeps the newest valid pose."""

    def __init__(self, node: Node, names: list[str], topic_template: str, pose_type: str,
                 need_heading: bool, max_speed: float | None = None, bounds=None) -> None:
        if pose_type not in POSE_TYPES:
            raise ValueError(f'pose_type must be one of {sorted(POSE_TYPES)}, got {pose_type!r}')
        self.node, self.names, self.need_heading = node, list(names), need_heading
        self.log = LogThrottle(node)
        self.latest: dict[str, tuple[Pose2D, int]] = {}
        self.dropped = 0
        self.implausible = 0
        self.rejected = {n: 0 for n in self.names}      # dropped + implausible, per robot
        self.max_speed = max_speed          # faster apparent motion: a bad frame, dropped
        self.bounds = bounds                # [xmin, xmax, ymin, ymax]; outside: dropped
        self.topics = {n: topic_for(topic_template, n) for n in self.names}
        transform = pose_type == 'TransformStamped'
        # Raw subscriptions: the pose is read from the serialized bytes (pose_from_cdr).
        self._subs = [node.create_subscription(
            POSE_TYPES[pose_type], self.topics[n],
            lambda data, n=n: self._on_pose(n, pose_from_cdr(data, transform)),
            qos_profile_sensor_data, raw=True) for n in self.names]

    def _on_pose(self, name: str, pose: Pose2D | None) -> None:
        if pose is None or (self.need_heading and pose.theta is None):
            self.dropped += 1
            self.rejected[name] += 1
            self.log('warning',
                     f'dropped a malformed or non-finite pose of {name} on {self.topics[name]}',
                     f'bad_{name}')
            return
        now = self.node.get_clock().now().nanoseconds
        reason = self._implausible(name, pose, now)
        if reason:
            self.implausible += 1
            self.rejected[name] += 1
            self.log('warning', f'dropped an implausible pose of {name}: {reason}',
                     f'implausible_{name}')
            return
        self.latest[name] = (pose, now)

    def _implausible(self, name: str, pose: Pose2D, now: int) -> str | None:
        """Why a finite pose cannot be the robot's (outside the table, or a jump), or None."""
        if self.bounds is not None:
            xmin, xmax, ymin, ymax = self.bounds
            if not (xmin <= pose.x <= xmax and ymin <= pose.y <= ymax):
                return f'({pose.x:.3g}, {pose.y:.3g}) is off the arena'
        if self.max_speed is not None and name in self.latest:
            last, stamp = self.latest[name]
            dt = max((now - stamp) * 1e-9, 1e-3)
            speed = math.hypot(pose.x - last.x, pose.y - last.y) / dt
            if speed > self.max_speed:
                return f'it moved at {speed:.3g} m/s (limit {self.max_speed:g})'
        return None

    def ages(self) -> dict[str, float | None]:
        """Seconds since each robot's newest valid pose arrived (None: never)."""
        now = self.node.get_clock().now().nanoseconds
        return {n: (now - self.latest[n][1]) * 1e-9 if n in self.latest else None
                for n in self.names}

    def stale(self, timeout: float) -> list[str]:
        """Names whose pose is missing or older than ``timeout`` seconds."""
        now = self.node.get_clock().now().nanoseconds
        return [n for n in self.names
                if n not in self.latest or (now - self.latest[n][1]) * 1e-9 > timeout]

    def poses(self, names: list[str] | None = None) -> np.ndarray:
        """(k, 3) array of x, y, theta (theta 0 where unknown) for ``names`` (default all)."""
        out = []
        for n in names or self.names:
            p = self.latest[n][0]
            out.append((p.x, p.y, 0.0 if p.theta is None else p.theta))
        return np.array(out, dtype=float).reshape(-1, 3)
