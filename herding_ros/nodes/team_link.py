"""TeamLink: dog_controller processes tell each other their proposals on one topic.

A team kind (distributed, allocated) run as one process per dog needs only each
teammate's proposal, its velocity for the next tick: every process sees every pose
and computes every row itself.  Standard message type only:
geometry_msgs/TwistStamped, ``header.frame_id`` the dog's name, ``header.stamp``
the sender's clock, ``twist.linear.x/y`` the proposal [m/s].

A teammate not heard for ``team_timeout`` is lost: this process defends without it
(its proposal counts as zero) and says so once; heard again, it is back.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node

#: The rows a node declares for its team (name, default, description[, lo, hi]).
TEAM = (
    (
        'controlled_dogs',
        [''],
        'the dogs of dog_names this process commands ([] or [""]: all of them); '
        'run one process per dog with a team kind (distributed, allocated)',
    ),
    ('team_topic', '/herding/team', "the team's proposals (geometry_msgs/TwistStamped)"),
    ('team_timeout', 0.5, 'a teammate silent this long is lost: defend without it [s]', 1e-3, 60.0),
)


def controlled_indices(dog_names: list[str], controlled: list[str]) -> list[int]:
    """Indices in dog_names of the controlled dogs (all for an empty list); a name not
    in dog_names is refused by name."""
    wanted = [c for c in controlled if c]
    unknown = [c for c in wanted if c not in dog_names]
    if unknown:
        raise ValueError(
            f'parameter controlled_dogs names {", ".join(map(repr, unknown))}, '
            f'not in dog_names {dog_names}'
        )
    if len(set(wanted)) != len(wanted):
        raise ValueError(f'parameter controlled_dogs repeats a name: {wanted}')
    return [dog_names.index(c) for c in wanted] or list(range(len(dog_names)))


class TeamLink:
    """Publishes this process's proposals and collects its teammates'."""

    def __init__(
        self, node: Node, dog_names: list[str], members: list[int], topic: str, timeout: float
    ):
        self.node, self.names, self.members = node, list(dog_names), list(members)
        self.timeout = float(timeout)
        self.teammates = [k for k in range(len(dog_names)) if k not in members]
        self.proposals = np.zeros((len(dog_names), 2))
        self.heard_at = {k: None for k in self.teammates}  # node clock [s]
        self.lost: set[int] = set(self.teammates)  # not heard yet: defend without them
        self.pub = node.create_publisher(TwistStamped, topic, 10)
        self.sub = node.create_subscription(TwistStamped, topic, self._on_proposal, 10)

    def _now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_proposal(self, msg: TwistStamped) -> None:
        name = msg.header.frame_id
        if name not in self.names:
            return
        k = self.names.index(name)
        u = (msg.twist.linear.x, msg.twist.linear.y)
        if k in self.members or not all(math.isfinite(v) for v in u):
            return
        self.proposals[k] = u
        self.heard_at[k] = self._now()

    def update(self, policy) -> None:
        """Hand the heard proposals to the policy; find who is lost, say who changed."""
        now = self._now()
        lost = {k for k, t in self.heard_at.items() if t is None or now - t > self.timeout}
        for k in sorted(lost - self.lost):
            self.node.get_logger().warning(
                f'teammate {self.names[k]} silent for more than {self.timeout:g} s: '
                'defending without it'
            )
        for k in sorted(self.lost - lost):
            self.node.get_logger().info(f'teammate {self.names[k]} heard: defending together')
        self.lost = lost
        if policy is not None and hasattr(policy, 'hear'):
            for k in self.teammates:
                policy.hear(k, self.proposals[k])
            policy.lost = set(lost)

    def lost_names(self) -> list[str]:
        """The teammates this process defends without (``~/status``)."""
        return [self.names[k] for k in sorted(self.lost)]

    def publish(self, u: np.ndarray) -> None:
        """This process's dogs' proposals (the commands it just sent)."""
        stamp = self.node.get_clock().now().to_msg()
        for k in self.members:
            msg = TwistStamped()
            msg.header.stamp, msg.header.frame_id = stamp, self.names[k]
            msg.twist.linear.x, msg.twist.linear.y = float(u[k, 0]), float(u[k, 1])
            self.pub.publish(msg)
