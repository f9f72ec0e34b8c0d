"""dog_controller at scale: 100 sheep x 20 dogs, poses at 100 Hz per robot, in one process.

    .venv/bin/python benchmarks/node_scale.py [--sheep 100 --dogs 20 --seconds 10]
    .venv/bin/python benchmarks/node_scale.py --controller predictive --sheep 4 --dogs 4
    .venv/bin/python benchmarks/node_scale.py --controller predictive --sheep 4 --dogs 4 --param predictive.block_time=0.5

Prints the intervals between dog 0's commands (median / p99 / max, against the
control period) as the node publishes them and as a robot receives them, in a
process of its own (adding the transport's delivery jitter), and the node's
CPU per wall second, beside the same run at 4 x 4 as the baseline in the same
process.  The poses come from a second process (as from a Vicon driver), on a ROS
domain of its own.  ``--in-process`` also prints the arrivals at a subscription
inside the node's own process, where each command waits behind the callbacks
queued on the same executor (a robot never sees that queue).  Wall clock on
purpose: this is the node as an operator runs it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 60))

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message

from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.messages import pose_msg


def layout(n: int, m: int):
    sheep = [f's{i}' for i in range(n)]
    dogs = [f'd{k}' for k in range(m)]
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, n)
    rad = rng.uniform(1.2, 2.0, n)
    sheep_xy = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    dog_ang = np.linspace(0, 2 * np.pi, m, endpoint=False)
    dog_xy = np.c_[0.7 * np.cos(dog_ang), 0.7 * np.sin(dog_ang)]
    return sheep, dogs, sheep_xy, dog_xy


def feed(n: int, m: int, seconds: float) -> None:
    """The Vicon stand-in: every robot's pose at 100 Hz, for ``seconds``."""
    sheep, dogs, sheep_xy, dog_xy = layout(n, m)
    context = Context()
    rclpy.init(context=context)
    feeder = rclpy.create_node('feeder', context=context)
    pubs = {
        name: feeder.create_publisher(PoseStamped, f'/vicon/{name}/{name}', qos_profile_sensor_data)
        for name in sheep + dogs
    }

    # Serialized once, only the stamp patched (a Vicon bridge is C++: the feeder's own
    # Python cost should not load the machine the node is measured on).
    stamp = feeder.get_clock().now().to_msg()
    frames = [
        (
            pubs[name],
            bytearray(serialize_message(pose_msg('PoseStamped', x, y, theta, stamp, 'world'))),
        )
        for names, xy, theta in ((sheep, sheep_xy, 0.0), (dogs, dog_xy, math.pi))
        for name, (x, y) in zip(names, xy)
    ]

    def publish():
        sec, nanosec = divmod(feeder.get_clock().now().nanoseconds, 10**9)
        for pub, frame in frames:
            struct.pack_into('<iI', frame, 4, sec, nanosec)  # after the CDR header
            pub.publish(bytes(frame))

    feeder.create_timer(0.01, publish)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(feeder)
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.01)
    rclpy.try_shutdown(context=context)


def robot(topic: str) -> None:
    """A robot's command subscriber: records arrival times (wall clock) until SIGTERM,
    then prints them as JSON on stdout (after a line 'receiving' at the first command,
    so that the measurement starts once this process hears the node)."""
    stamps: list[float] = []
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('robot', context=context)

    def arrived(_msg) -> None:
        if not stamps:
            print('receiving', flush=True)
        stamps.append(time.time())

    node.create_subscription(Twist, topic, arrived, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def stop(signum, frame):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, stop)
    try:
        while True:
            executor.spin_once(timeout_sec=0.05)
    finally:
        print(json.dumps(stamps), flush=True)
        rclpy.try_shutdown(context=context)


def gap_figures(stamps: list[float], wall0: float, wall1: float) -> dict:
    """Median / p99 / max inter-arrival (ms) and mean rate of the stamps in [wall0, wall1]."""
    inside = [t for t in stamps if wall0 <= t <= wall1]
    gaps = np.diff(inside[len(inside) // 5 :]) * 1e3  # skip the start-up
    if len(gaps) < 2:
        raise RuntimeError(
            f'only {len(inside)} commands arrived in the {wall1 - wall0:.1f} s '
            'window: too short, or the machine too loaded'
        )
    return {
        'median_ms': float(np.median(gaps)),
        'p99_ms': float(np.percentile(gaps, 99)),
        'max_ms': float(gaps.max()),
        'rate_hz': 1e3 / float(np.mean(gaps)),
    }


class StampedPublisher:
    """A publisher that notes the wall time of every publish (the node's side)."""

    def __init__(self, pub, stamps: list[float]) -> None:
        self.pub, self.stamps = pub, stamps

    def publish(self, msg) -> None:
        self.pub.publish(msg)
        self.stamps.append(time.time())

    def __getattr__(self, name):
        return getattr(self.pub, name)


def make_executor(kind: str, context):
    """rclpy's SingleThreadedExecutor, or its EventsExecutor (``events``)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run(
    n: int,
    m: int,
    seconds: float,
    rate: float = 50.0,
    controller: str = 'paper',
    executor_kind: str = 'single',
    extra: tuple = (),
) -> dict:
    sheep, dogs, _, _ = layout(n, m)
    feeder_proc = subprocess.Popen(
        [sys.executable, __file__, '--feed', str(n), str(m), str(seconds + 5.0)]
    )
    robot_proc = subprocess.Popen(
        [sys.executable, __file__, '--robot', '/d0/cmd_vel'], stdout=subprocess.PIPE, text=True
    )
    try:
        return _measure(
            feeder_proc, robot_proc, sheep, dogs, rate, controller, seconds, executor_kind, extra
        )
    finally:  # whatever happened, no helper process outlives the measurement
        for proc in (robot_proc, feeder_proc):
            if proc.poll() is None:
                proc.kill()
            proc.wait()


def _measure(
    feeder_proc, robot_proc, sheep, dogs, rate, controller, seconds, executor_kind, extra
) -> dict:
    context = Context()
    rclpy.init(context=context)
    params = [
        Parameter('sheep_names', value=sheep),
        Parameter('dog_names', value=dogs),
        Parameter('zones', value=[0.0, 0.0, 0.3]),
        Parameter('arena', value=[]),
        Parameter('control_rate', value=rate),
        Parameter('p1', value=3.0),
        Parameter('p2', value=3.0),
        Parameter('pose_timeout', value=1.0),
        Parameter('controller', value=controller),
    ]
    if controller != 'paper':
        params.append(Parameter('dog_max_speed', value=0.5))
    params += [Parameter(name, value=value) for name, value in extra]
    node = DogController(context=context, parameter_overrides=params)
    stamps, sent = [], []
    node.commands.pubs[0] = StampedPublisher(node.commands.pubs[0], sent)
    node.create_subscription(Twist, '/d0/cmd_vel', lambda _: stamps.append(time.time()), 10)
    executor = make_executor(executor_kind, context)
    executor.add_node(node)
    robot_lines: list[str] = []
    reader = threading.Thread(target=lambda: robot_lines.extend(robot_proc.stdout), daemon=True)
    reader.start()
    give_up = time.perf_counter() + 60.0
    while len(stamps) < 10 or not robot_lines:  # until commands flow to both (events)
        executor.spin_once(timeout_sec=0.05)
        if feeder_proc.poll() is not None or time.perf_counter() > give_up:
            robot_proc.kill()
            feeder_proc.kill()
            raise RuntimeError(
                'no commands: the pose feeder, the node or the robot process '
                'did not hear each other within 60 s'
            )
    del stamps[:]
    cpu0, wall0, start = time.process_time(), time.time(), time.perf_counter()
    while time.perf_counter() - start < seconds:
        executor.spin_once(timeout_sec=0.01)
    cpu = (time.process_time() - cpu0) / (time.perf_counter() - start)
    wall1 = time.time()
    robot_proc.terminate()
    robot_proc.wait(timeout=30)
    reader.join(timeout=30)
    robot_stamps = json.loads(robot_lines[-1])
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    feeder_proc.kill()
    feeder_proc.wait()
    return {
        **gap_figures(robot_stamps, wall0, wall1),
        'in_process': gap_figures(stamps, wall0, wall1),
        'published': gap_figures(sent, wall0, wall1),
        'cpu': cpu,
        'overruns': node.overruns,
        'commands': len(stamps),
    }


def main() -> int:
    if sys.argv[1:2] == ['--feed']:
        feed(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))
        return 0
    if sys.argv[1:2] == ['--robot']:
        robot(sys.argv[2])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sheep', type=int, default=100)
    ap.add_argument('--dogs', type=int, default=20)
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--controller', default='paper', help='controller kind (baseline: paper)')
    ap.add_argument(
        '--executor',
        choices=('single', 'events'),
        default='events',
        help="the node's executor (default: events, as the nodes spin; the 4 x 4 baseline: single)",
    )
    ap.add_argument(
        '--in-process',
        action='store_true',
        help="also the arrivals at a subscription in the node's own process",
    )
    ap.add_argument(
        '--param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='a further dog_controller parameter (a number), e.g. '
        'predictive.block_time=0.5; not applied to the baseline',
    )
    args = ap.parse_args()
    extra = []
    for text in args.param:
        name, _, value = text.partition('=')
        try:
            extra.append((name, float(value)))
        except ValueError:
            ap.error(f'--param must be NAME=NUMBER, got {text!r}')
    for n, m, kind, ex, more in (
        (4, 4, 'paper', 'single', ()),
        (args.sheep, args.dogs, args.controller, args.executor, tuple(extra)),
    ):
        r = run(n, m, args.seconds, controller=kind, executor_kind=ex, extra=more)
        q = r['published']
        print(
            f'{kind:10s} {ex:6s} {n:4d} sheep x {m:3d} dogs: CPU {100 * r["cpu"]:.0f} % of a '
            f'core, {r["overruns"]} overruns logged',
            flush=True,
        )
        rows = [('published by the node', r['published']), ('received by a robot process', r)]
        if args.in_process:
            rows.append(("received in the node's process", r['in_process']))
        for label, q in rows:
            print(
                f'    {label:31s} every {q["median_ms"]:.1f} ms median, p99 '
                f'{q["p99_ms"]:.1f} ms, max {q["max_ms"]:.1f} ms ({q["rate_hz"]:.1f} Hz '
                'of 50)',
                flush=True,
            )
    return 0


if __name__ == '__main__':
    sys.exit(main())
