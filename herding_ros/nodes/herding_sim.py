"""herding_sim: the whole arena in one process, over real ROS topics, in simulated time.

mock_vicon (the dog robots and their motion capture), sheep_simulator (virtual
sheep) and dog_controller run in one executor exactly as they would on the
arena, talking over their topics.  A /clock publisher drives simulated time
(every node has use_sim_time), so ``--realtime-factor 10`` runs ten times faster
than the wall clock and ``inf`` as fast as the machine can.  At the end it
prints the outcome, and writes a trajectory picture (Fig. 3 style) and a CSV of
all poses.

    herding_sim --scenario config/arena.yaml --realtime-factor inf --out herding_sim_out
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock

from herding_ros.sim.head_start import head_start
from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.messages import POSE_TYPES, pose_from_msg, topic_for
from herding_ros.nodes.mock_vicon import MockVicon
from herding_ros.nodes.parameters import spec_parameters
from herding_ros.nodes.sheep_simulator import SheepSimulator
from herding_ros.sim.scenario import Scenario, default_arena, load_scenario
from herding_ros.sim.simulation import Trajectory, outcome_metrics
from herding_ros.core.unicycle import offset_points

KHEPERA_TOP_SPEED = 1.0      # m/s, wheel top speed (docs/hardware.md)
RECORD_RATE = 50.0           # Hz


def _names(prefix: str, count: int) -> list[str]:
    return [f'{prefix}{i + 1}' for i in range(count)]


def initial_dog_poses(scenario: Scenario) -> np.ndarray:
    """Unicycle poses whose offset points are the scenario's dog positions, facing the flock."""
    dogs = np.asarray(scenario.dogs)
    flock = np.asarray(scenario.sheep).mean(axis=0)
    theta = np.arctan2(flock[1] - dogs[:, 1], flock[0] - dogs[:, 0])
    d = scenario.offset_distance
    centres = dogs - d * np.c_[np.cos(theta), np.sin(theta)]
    return np.c_[centres, theta]


def node_parameters(scenario: Scenario, pose_type: str = 'PoseStamped') -> dict:
    """Parameter overrides for the three nodes, all derived from one scenario.

    The controller gets every ControlSpec field under its own name (spec_parameters),
    so a scenario runs over ROS exactly as it runs in the core simulation.
    """
    sheep, dogs = _names('sheep', len(scenario.sheep)), _names('dog', len(scenario.dogs))
    common = dict(pose_type=pose_type, use_sim_time=True)
    max_v = scenario.dog_max_speed or KHEPERA_TOP_SPEED
    controller = dict(common, sheep_names=sheep, dog_names=dogs, **spec_parameters(scenario),
                      max_linear_speed=float(max_v), max_angular_speed=10.0)
    shepherd = dict(common, sheep_names=sheep, dog_names=dogs,
                    **spec_parameters(scenario, ('k_s', 'k_g', 'k_d', 'r_s', 'goal')),
                    initial_positions=[float(v) for v in np.ravel(scenario.sheep)],
                    sim_rate=100.0, substeps=5, dog_offset_distance=scenario.offset_distance)
    vicon = dict(common, robot_names=dogs,
                 initial_poses=[float(v) for v in initial_dog_poses(scenario).ravel()],
                 mocap_rate=100.0, max_linear_speed=KHEPERA_TOP_SPEED * 1.0,
                 max_angular_speed=20.0)
    return {'dog_controller': controller, 'sheep_simulator': shepherd, 'mock_vicon': vicon}


def overrides(values: dict) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


class Recorder(Node):
    """Samples the latest pose of every robot at RECORD_RATE (sim time)."""

    def __init__(self, sheep, dogs, offset, pose_type='PoseStamped', **kwargs) -> None:
        super().__init__('herding_recorder', **kwargs)
        self.names = list(sheep) + list(dogs)
        self.n_sheep, self.offset = len(sheep), offset
        self.latest: dict = {}
        self.samples: list = []
        self.subs = [self.create_subscription(POSE_TYPES[pose_type],
                                              topic_for('/vicon/{name}/{name}', n),
                                              lambda m, n=n: self._on(n, m), qos_profile_sensor_data)
                     for n in self.names]
        self.timer = self.create_timer(1.0 / RECORD_RATE, self.sample)

    def _on(self, name, msg) -> None:
        pose = pose_from_msg(msg)
        if pose is not None:
            self.latest[name] = (pose.x, pose.y, pose.theta or 0.0)

    def sample(self) -> None:
        if len(self.latest) < len(self.names):
            return
        t = self.get_clock().now().nanoseconds * 1e-9
        poses = np.array([self.latest[n] for n in self.names])
        sheep = poses[:self.n_sheep, :2]
        dogs = offset_points(poses[self.n_sheep:], self.offset)
        self.samples.append((t, sheep, dogs))


def drain(executor: SingleThreadedExecutor, limit: int = 1000) -> int:
    """Run every callback that is ready now (no waiting); returns how many ran."""
    for count in range(limit):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ShutdownException):
            return count
        handler()
        if handler.exception() is not None:
            raise handler.exception()
    return limit


@dataclass
class ArenaResult:
    """What one arena run produced."""

    trajectory: Trajectory
    metrics: dict
    wall_time: float


def run_arena(scenario: Scenario, realtime_factor: float = math.inf,
              context: Context | None = None, step: float = 0.005) -> ArenaResult:
    """Run the three nodes on ``scenario`` for its duration in simulated time."""
    own = context is None
    if own:
        context = Context()
        rclpy.init(context=context)
    params = node_parameters(scenario)
    nodes = []
    executor = SingleThreadedExecutor(context=context)
    try:
        vicon = MockVicon(context=context, parameter_overrides=overrides(params['mock_vicon']))
        shepherd = SheepSimulator(context=context,
                                  parameter_overrides=overrides(params['sheep_simulator']))
        controller = DogController(context=context,
                                   parameter_overrides=overrides(params['dog_controller']))
        recorder = Recorder(params['dog_controller']['sheep_names'],
                            params['dog_controller']['dog_names'], scenario.offset_distance,
                            context=context, parameter_overrides=[Parameter('use_sim_time',
                                                                            value=True)])
        clock_node = Node('herding_clock', context=context)
        clock_pub = clock_node.create_publisher(Clock, '/clock', 10)
        nodes = [vicon, shepherd, controller, recorder, clock_node]
        for n in nodes:
            executor.add_node(n)
        start = time.perf_counter()
        steps = int(round(scenario.duration / step))
        for k in range(steps + 1):
            ns = int(round(k * step * 1e9))
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
            clock_pub.publish(msg)
            drain(executor)
            if math.isfinite(realtime_factor):
                ahead = k * step / realtime_factor - (time.perf_counter() - start)
                if ahead > 0:
                    time.sleep(ahead)
        wall = time.perf_counter() - start
        traj = _trajectory(recorder.samples, len(scenario.sheep), len(scenario.dogs))
        metrics = outcome_metrics(scenario, traj, controller.failures, 0.0)
        metrics.update(controller_ticks=controller.ticks, stale_ticks=controller.stale_ticks,
                       samples=len(recorder.samples))
        traj.metrics = metrics
        controller.on_shutdown()
        return ArenaResult(traj, metrics, wall)
    finally:
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)


def _trajectory(samples, n, m) -> Trajectory:
    if not samples:
        empty = np.zeros((1, n, 2)) * np.nan
        return Trajectory(np.zeros(1), empty, np.zeros((1, m, 2)) * np.nan, np.zeros((0, m, 2)),
                          error='no poses were recorded')
    t = np.array([s[0] for s in samples])
    sheep = np.stack([s[1] for s in samples])
    dogs = np.stack([s[2] for s in samples])
    vel = np.diff(dogs, axis=0) * RECORD_RATE
    return Trajectory(t, sheep, dogs, vel)


def write_csv(path: Path, traj: Trajectory) -> Path:
    """All recorded poses: t, sheep{i}_x, sheep{i}_y, ..., dog{k}_x, dog{k}_y."""
    n, m = traj.sheep.shape[1], traj.dogs.shape[1]
    header = ['t'] + [f'sheep{i + 1}_{c}' for i in range(n) for c in 'xy'] + \
        [f'dog{k + 1}_{c}' for k in range(m) for c in 'xy']
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for t, s, d in zip(traj.times, traj.sheep, traj.dogs):
            w.writerow([f'{t:.3f}', *np.round(s.ravel(), 5), *np.round(d.ravel(), 5)])
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='herding_sim', description=__doc__.split('\n')[0])
    parser.add_argument('--scenario', default=None,
                        help='scenario YAML (default: the embedded arena scenario)')
    parser.add_argument('--realtime-factor', type=float, default=1.0,
                        help='simulated seconds per wall second; inf = as fast as possible')
    parser.add_argument('--duration', type=float, default=None, help='override the duration [s]')
    parser.add_argument('--out', default='herding_sim_out', help='folder for PNG and CSV')
    args = parser.parse_args(argv)
    if not args.realtime_factor > 0:
        parser.error('--realtime-factor must be > 0 (inf for as fast as possible)')
    try:
        scenario = load_scenario(args.scenario) if args.scenario else default_arena()
        if args.duration is not None:
            scenario = scenario.with_(duration=args.duration)
    except (OSError, ValueError) as exc:
        parser.error(str(exc))
    result = run_arena(scenario, args.realtime_factor)
    out = Path(args.out)
    from herding_ros.sim.plotting import plot_trajectory  # noqa: PLC0415
    png = plot_trajectory(scenario, result.trajectory, out / f'{scenario.name}.png')
    csv_path = write_csv(out / f'{scenario.name}.csv', result.trajectory)
    m = result.metrics
    print(f"scenario {scenario.name}: {len(scenario.sheep)} sheep, {len(scenario.dogs)} dogs, "
          f"{scenario.duration:g} s simulated in {result.wall_time:.1f} s wall")
    print(f"  breach: {'NO' if m['success'] else 'YES'}"
          + (f" (first at t = {m['breach_time']:.2f} s)" if m['breach_time'] is not None else ''))
    for i, c in enumerate(m['closest_per_zone']):
        print(f'  closest approach to zone/pen {i}: {c:+.3f} m from its boundary')
    print(f"  closest dog-sheep distance: {m['closest_dog_sheep']:.3f} m")
    print(f"  QP failures: {m['qp_failures']} of {m['controller_ticks']} ticks")
    lead = head_start(scenario)
    m['head_start'] = lead if math.isfinite(lead) else None      # JSON has no infinity
    print('  dogs\' head start: ' + (
        'the flock, undisturbed, breaches nothing' if m['head_start'] is None else
        f"{lead:+.2f} s ({'some' if lead >= 0 else 'no'} dog can reach the flock's way in first)"))
    print(f'  picture: {png}\n  poses:   {csv_path}')
    print(json.dumps({k: v for k, v in m.items()}, default=str))
    return 0 if m['error'] is None else 1


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
