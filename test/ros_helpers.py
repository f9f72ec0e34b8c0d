"""Helpers for node tests: a fresh context per test, spinning until a condition holds."""

import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from herding_ros.nodes.messages import pose_msg


class RosHarness:
    """A Context, an executor and a helper node for publishing and collecting messages."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = rclpy.create_node('test_harness', context=self.context)
        self.executor.add_node(self.node)
        self.nodes = [self.node]
        self.inbox: dict[str, list] = {}
        self._pubs: dict = {}

    def add(self, cls, **params):
        """Create a node of ``cls`` with parameter overrides and spin it with the harness."""
        node = cls(context=self.context,
                   parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def collect(self, msg_type, topic: str, sensor: bool = False) -> list:
        box = self.inbox.setdefault(topic, [])
        qos = qos_profile_sensor_data if sensor else 10
        self.node.create_subscription(msg_type, topic, box.append, qos)
        return box

    def publish(self, msg_type, topic: str, msg, sensor: bool = True) -> None:
        if topic not in self._pubs:
            qos = qos_profile_sensor_data if sensor else 10
            self._pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        self._pubs[topic].publish(msg)

    def publish_pose(self, name: str, x: float, y: float, theta: float = 0.0,
                     pose_type: str = 'PoseStamped') -> None:
        from herding_ros.nodes.messages import POSE_TYPES
        msg = pose_msg(pose_type, x, y, theta, self.node.get_clock().now().to_msg(), 'world', name)
        self.publish(POSE_TYPES[pose_type], f'/vicon/{name}/{name}', msg)

    def spin(self, seconds: float, until=None, every=None) -> bool:
        """Spin for up to ``seconds``; call ``every()`` between spins; stop when ``until()``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if every is not None:
                every()
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until is None

    def close(self) -> None:
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.context)
