"""How many good motion-capture frames the pose tracker rejects, and whether it rejects
every teleport: robots at 0.3 m/s, 2 mm noise, frames delivered in bursts over DDS.

    .venv/bin/python tools/pose_trust.py --rates 100,300 --seconds 30 --load 2

Each robot drives a circle at ``--speed``; the tool stamps every frame with its capture
time and publishes ``--burst`` frames back to back (a motion-capture PC that flushes
several frames at once, a loaded machine that handles them late); every ``--teleport-every``
-th frame is moved ``--teleport`` m instead (a swapped marker, a ghost) and must be
rejected.  ``--load K`` runs K busy processes beside it.  dog_controller's defaults
decide: max_pose_speed 5 m/s, no bounds.  Prints one table row per rate.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time

from herding_ros.cli import OneLineParser
from herding_ros.nodes.herding_sim import isolate
from herding_ros.nodes.messages import POSE_TYPES, pose_msg
from herding_ros.nodes.pose_tracker import PoseTracker


class Judged(PoseTracker):
    """A PoseTracker that books, per frame stamp, whether the frame was taken."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.verdicts: dict[int, bool] = {}

    def _on_pose(self, name, pose) -> None:
        super()._on_pose(name, pose)
        if pose is not None:
            kept = self.latest.get(name)
            self.verdicts[pose.stamp_ns] = kept is not None and kept[0].stamp_ns == pose.stamp_ns


def _busy() -> None:
    while True:
        pass


def measure(
    rate: float,
    seconds: float,
    robots: int,
    burst: int,
    speed: float,
    noise: float,
    teleport: float,
    every: int,
    seed: int,
) -> tuple[int, int, int, int]:
    """(good frames, good rejected, teleports, teleports rejected) at one rate."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('pose_trust', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    names = [f'r{k}' for k in range(robots)]
    tracker = Judged(node, names, '/vicon/{name}/{name}', 'PoseStamped', True, max_speed=5.0)
    pubs = [
        node.create_publisher(POSE_TYPES['PoseStamped'], f'/vicon/{n}/{n}', qos_profile_sensor_data)
        for n in names
    ]
    rng = np.random.default_rng(seed)
    radius = 0.5
    good = bad = 0
    teleport_stamps: set[int] = set()
    frames = int(seconds * rate)
    start = node.get_clock().now().nanoseconds
    try:
        for first in range(0, frames, burst):
            due = start + int(first * 1e9 / rate)
            while node.get_clock().now().nanoseconds < due:  # wait for the frames' time
                executor.spin_once(timeout_sec=0.0005)
            for f in range(first, min(first + burst, frames)):
                t = f / rate
                stamp = start + int(t * 1e9)
                for k, pub in enumerate(pubs):
                    ang = speed * t / radius + k
                    x, y = radius * math.cos(ang) + 2 * k, radius * math.sin(ang)
                    x, y = x + rng.normal(0, noise), y + rng.normal(0, noise)
                    unique = stamp + k  # one stamp per robot and frame
                    if every and f % every == every - 1:
                        x += teleport
                        teleport_stamps.add(unique)
                    pub.publish(
                        pose_msg(
                            'PoseStamped',
                            x,
                            y,
                            ang + math.pi / 2,
                            Time(nanoseconds=unique).to_msg(),
                            'map',
                            names[k],
                        )
                    )
        end = node.get_clock().now().nanoseconds + int(0.5e9)
        while node.get_clock().now().nanoseconds < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    for stamp, kept in tracker.verdicts.items():
        if stamp in teleport_stamps:
            continue
        good += 1
        bad += not kept
    arrived = [s for s in teleport_stamps if s in tracker.verdicts]
    rejected_teleports = sum(not tracker.verdicts[s] for s in arrived)
    lost = frames * robots - good - len(arrived)  # never delivered (best-effort QoS)
    if lost:
        print(
            f'  ({lost} frames at {rate:g} Hz never arrived (the first, before the '
            'subscriptions matched, or dropped by DDS): not counted)'
        )
    return good, bad, len(arrived), rejected_teleports


def main(argv=None) -> int:
    p = OneLineParser(prog='pose_trust', description=__doc__.split('\n')[0])
    p.add_argument('--rates', default='100,300')
    p.add_argument('--seconds', type=float, default=30.0)
    p.add_argument('--robots', type=int, default=3)
    p.add_argument('--burst', type=int, default=3)
    p.add_argument('--speed', type=float, default=0.3)
    p.add_argument('--noise', type=float, default=0.002)
    p.add_argument('--teleport', type=float, default=0.3)
    p.add_argument('--teleport-every', type=int, default=50)
    p.add_argument('--load', type=int, default=0, help='busy processes beside the tool')
    p.add_argument('--seed', type=int, default=0)
    args = p.parse_args(argv)
    try:
        rates = [float(r) for r in args.rates.split(',')]
    except ValueError:
        p.error(f'--rates must be numbers, got {args.rates!r}')
    if (
        not all(0 < r <= 2000 for r in rates)
        or args.seconds <= 0
        or args.robots < 1
        or args.burst < 1
        or args.load < 0
    ):
        p.error('--rates in (0, 2000], --seconds > 0, --robots, --burst >= 1, --load >= 0')
    isolate()
    hogs = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.load)]
    for h in hogs:
        h.start()
    try:
        print(
            f'| rate [Hz] | good frames | good rejected | share | teleports arrived | rejected |'
            f'  (burst {args.burst}, noise {args.noise * 1e3:g} mm, {args.speed:g} m/s, '
            f'load {args.load} on {os.cpu_count()} cores)'
        )
        print('|---|---|---|---|---|---|')
        for rate in rates:
            good, bad, tele, caught = measure(
                rate,
                args.seconds,
                args.robots,
                args.burst,
                args.speed,
                args.noise,
                args.teleport,
                args.teleport_every,
                args.seed,
            )
            print(
                f'| {rate:g} | {good} | {bad} | {100.0 * bad / max(good, 1):.3f} % | '
                f'{tele} | {caught} |',
                flush=True,
            )
    finally:
        for h in hogs:
            h.terminate()
    return 0


if __name__ == '__main__':
    sys.exit(main())
