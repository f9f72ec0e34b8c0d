"""Record every topic of an in-process ROS graph into a rosbag2 (MCAP) folder.

``ros2 bag play`` and Foxglove open the result.  The ``rosbags`` package writes
rosbag2 without a ROS install (this package runs from PyPI wheels, where the
rosbag2 C++ stack is not available); rclpy hands us each message already
serialized (``raw=True``), so nothing is converted on the way.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

try:  # optional: only needed with --bag
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
except ImportError:  # pragma: no cover - reported when asked for
    Writer = None


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' (e.g. geometry_msgs/msg/Twist)."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class BagRecorder:
    """Subscribes to every topic ``node`` sees and writes each message as it arrives."""

    def __init__(self, node: Node, folder: Path) -> None:
        if Writer is None:
            raise ValueError('--bag needs the rosbags package: pip install rosbags')
        folder = Path(folder)
        if folder.exists():
            raise ValueError(f'--bag {folder}: already exists (rosbag2 writes a new folder)')
        self.node = node
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict = {}
        self.subs: list = []
        self.count = 0

    def subscribe_all(self) -> None:
        """Add a subscription for every topic not recorded yet (call after nodes exist)."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.connections or not types:
                continue
            msgtype = types[0]
            if msgtype not in self.typestore.types:
                continue
            self.connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
            self.subs.append(
                self.node.create_subscription(
                    message_class(msgtype),
                    topic,
                    lambda data, t=topic: self._write(t, data),
                    qos_profile_sensor_data,
                    raw=True,
                )
            )

    def _write(self, topic: str, data: bytes) -> None:
        stamp = self.node.get_clock().now().nanoseconds
        self.writer.write(self.connections[topic], stamp, data)
        self.count += 1

    def close(self) -> None:
        self.writer.close()
