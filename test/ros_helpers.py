"""Helpers for node tests: a fresh context per test, nodes on simulated time.

In-process node tests never wait on wall-clock windows: the harness owns /clock,
every node it adds runs on ``use_sim_time``, and ``advance(seconds)`` moves
simulated time in small steps, each step only after every node's clock has
caught up (an event, however loaded the machine).  ``spin`` (wall clock, until
a condition) is for tests that talk to another process.
"""

import time

import rclpy
from rclpy.context import Context
from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock

#: Simulated time at the start of every test (0 would read as "no clock yet").
START_NS = 1_000_000_000
#: How long a step may wait for the nodes' clocks before the test fails (a hang, not a timing).
SYNC_LIMIT = 60.0

from herding_ros.nodes.messages import pose_msg


class RosHarness:
    """A Context, an executor and a helper node for publishing and collecting messages."""

    def __init__(self, sim_time: bool = True) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.sim_time = sim_time
        self.node = rclpy.create_node(
            'test_harness',
            context=self.context,
            parameter_overrides=[Parameter('use_sim_time', value=sim_time)],
        )
        self.executor.add_node(self.node)
        self.nodes = [self.node]
        self.inbox: dict[str, list] = {}
        self._pubs: dict = {}
        self.now_ns = START_NS
        if sim_time:
            self._clock = self.node.create_publisher(Clock, '/clock', 10)
            self._tick()

    def add(self, cls, namespace: str | None = None, **params):
        """Create a node of ``cls`` with parameter overrides, on the harness's clock."""
        if self.sim_time:
            params.setdefault('use_sim_time', True)
        extra = {} if namespace is None else {'namespace': namespace}
        node = cls(
            context=self.context,
            **extra,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def remove(self, node) -> None:
        """Take a node out and destroy it, as if its process had ended."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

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

    def publish_pose(
        self, name: str, x: float, y: float, theta: float = 0.0, pose_type: str = 'PoseStamped'
    ) -> None:
        from herding_ros.nodes.messages import POSE_TYPES

        msg = pose_msg(pose_type, x, y, theta, self.node.get_clock().now().to_msg(), 'world', name)
        self.publish(POSE_TYPES[pose_type], f'/vicon/{name}/{name}', msg)

    def _tick(self) -> None:
        """Publish the harness time; return when every node's clock reads it."""
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(self.now_ns, 1_000_000_000)
        self._clock.publish(msg)
        deadline = time.monotonic() + SYNC_LIMIT
        while any(n.get_clock().now().nanoseconds < self.now_ns for n in self.nodes):
            if time.monotonic() > deadline:
                raise AssertionError('the nodes never received the simulated clock')
            self.executor.spin_once(timeout_sec=0.01)
        self.drain()

    def drain(self, limit: int = 10_000) -> None:
        """Run every callback that is ready now."""
        for _ in range(limit):
            try:
                handler, _, _ = self.executor.wait_for_ready_callbacks(timeout_sec=0.0)
            except (TimeoutException, ShutdownException):
                return
            handler()
            if handler.exception() is not None:
                raise handler.exception()

    def advance(self, seconds: float, until=None, every=None, step: float = 0.005) -> bool:
        """Move simulated time by ``seconds``; ``every()`` each step; stop when ``until()``."""
        for _ in range(max(1, int(round(seconds / step)))):
            if every is not None:
                every()
            self.now_ns += int(round(step * 1e9))
            self._tick()
            if until is not None and until():
                return True
        return until is None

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

    def call_enable(self, node, value: bool):
        """The reply of ``node``'s ``~/enable`` service to ``value`` (simulated time)."""
        from std_srvs.srv import SetBool

        client = self.node.create_client(SetBool, f'{node.get_fully_qualified_name()}/enable')
        assert self.advance(2.0, until=client.service_is_ready)
        future = client.call_async(SetBool.Request(data=value))
        assert self.advance(2.0, until=future.done)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.context)
