"""herding_sim: the whole arena in one process, over real ROS topics, in simulated time.

mock_vicon (the robots and their motion capture), sheep_simulator (virtual sheep,
or the sheep robots' controller) and dog_controller run in one executor exactly
as they would on the arena, talking over their topics.  A /clock publisher drives
simulated time (every node has use_sim_time), so ``--realtime-factor 10`` runs
ten times faster than the wall clock and ``inf`` as fast as the machine can.

The run is isolated: its ROS graph does not discover other processes (so two runs
on one domain never read each other's clock or poses), and a check reports any
foreign publisher on its topics anyway.  The outcome is measured on the *true*
simulated states, not on the noisy motion-capture frames.  It prints the
outcome, writes a trajectory picture (Fig. 3 style) and a CSV of all true
positions, and with ``--check`` exits 1 when a sheep breached or a dog collided.

    herding_sim --scenario config/arena.yaml --realtime-factor inf --out herding_sim_out
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from herding_ros.cli import OneLineParser, require_writable
from herding_ros.control.registry import kind as controller_kind
from herding_ros.nodes.bag import BagRecorder
from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.messages import topic_for
from herding_ros.nodes.mock_vicon import MOCAP_KEYS, MockVicon
from herding_ros.nodes.parameters import spec_parameters
from herding_ros.nodes.sheep_simulator import SheepSimulator
from herding_ros.sim.arena import initial_headings
from herding_ros.sim.contact import class_counts
from herding_ros.sim.head_start import head_start
from herding_ros.sim.outcome import CONTACT_KEYS, Trajectory, outcome_metrics
from herding_ros.sim.scenario import Scenario, default_arena, load_scenario

RECORD_RATE = 50.0  # Hz
#: Exit status of ``--check`` when a sheep breached or a dog collided with a sheep.
EXIT_LOST = 1


def auto_or_number(text: str):
    """'auto' or a float (a flag whose scenario key may be either)."""
    return 'auto' if text == 'auto' else float(text)


#: Flags that override the scenario key of the same name (dashes for underscores).
FLAG_KEYS = {
    'controller': str,
    'sheep_mode': str,
    'dog_mode': str,
    'sheep_max_speed': float,
    'dog_max_speed': float,
    'mocap_noise': float,
    'mocap_heading_noise': float,
    'mocap_latency': float,
    'mocap_drop': float,
    'mocap_rate': float,
    'control_rate': float,
    'seed': int,
    'duration': float,
    'walls': str,
    'collision_bodies': str,
    'collision_margin': auto_or_number,
}


def _names(prefix: str, count: int) -> list[str]:
    return [f'{prefix}{i + 1}' for i in range(count)]


def initial_poses(points, theta: np.ndarray, d: float) -> np.ndarray:
    """Unicycle poses whose offset points are ``points`` with headings ``theta``."""
    pts = np.asarray(points, dtype=float)
    return np.c_[pts - d * np.c_[np.cos(theta), np.sin(theta)], theta]


def node_parameters(scenario: Scenario, pose_type: str = 'PoseStamped') -> dict:
    """Parameter overrides for the three nodes, all derived from one scenario.

    The controller gets every ControlSpec field under its own name (spec_parameters),
    so a scenario runs over ROS as it runs in the core loop.  mock_vicon simulates
    every robot (the dogs, and the sheep in robot mode) with the scenario's wheels,
    walls and motion-capture imperfections; sheep_simulator integrates virtual
    sheep or drives the sheep robots.
    """
    sheep, dogs = _names('sheep', len(scenario.sheep)), _names('dog', len(scenario.dogs))
    common = dict(pose_type=pose_type, use_sim_time=True, sheep_names=sheep, dog_names=dogs)
    return {
        'dog_controller': _controller_parameters(scenario, common),
        'sheep_simulator': _sheep_parameters(scenario, common),
        'mock_vicon': _vicon_parameters(scenario, common),
    }


def _top_speeds(scenario: Scenario) -> tuple[float, float]:
    """The wheels' top linear (m/s) and turning (rad/s) speeds."""
    top_v = float(scenario.wheel_max_speed)
    return top_v, 2.0 * top_v / scenario.wheel_base


def _controller_parameters(scenario: Scenario, common: dict) -> dict:
    top_v, top_turn = _top_speeds(scenario)
    controller = dict(
        common,
        **spec_parameters(scenario),
        max_linear_speed=min(float(scenario.dog_max_speed or top_v), top_v),
        max_angular_speed=top_turn,
    )
    # The node alone cannot know the loop's latency: give it the scenario's margins.
    controller['collision_margin'] = float(scenario.latency_margin)
    controller['dog_separation'] = float(scenario.separation_radius or 0.0)
    return controller


def _sheep_parameters(scenario: Scenario, common: dict) -> dict:
    top_v, top_turn = _top_speeds(scenario)
    return dict(
        common,
        mode='robot' if scenario.sheep_mode == 'robot' else 'virtual',
        **spec_parameters(
            scenario, ('k_s', 'k_g', 'k_d', 'r_s', 'goal', 'sheep_max_speed', 'robot_radius')
        ),
        sheep_reach_margin=float(scenario.sheep_reach - 2 * scenario.robot_radius),
        initial_positions=[float(v) for v in np.ravel(scenario.sheep)],
        sim_rate=100.0,
        substeps=5,
        dog_offset_distance=scenario.offset_distance,
        offset_distance=scenario.offset_distance,
        max_linear_speed=min(float(scenario.sheep_max_speed or top_v), top_v),
        max_angular_speed=top_turn,
    )


def _vicon_parameters(scenario: Scenario, common: dict) -> dict:
    top_v, top_turn = _top_speeds(scenario)
    dog_th, sheep_th = initial_headings(scenario)
    poses = [initial_poses(scenario.dogs, dog_th, scenario.offset_distance)]
    robots = list(common['dog_names'])
    if scenario.sheep_mode == 'robot':
        poses.append(initial_poses(scenario.sheep, sheep_th, scenario.offset_distance))
        robots += common['sheep_names']
    return dict(
        pose_type=common['pose_type'],
        use_sim_time=True,
        robot_names=robots,
        initial_poses=[float(v) for v in np.concatenate(poses).ravel()],
        **{key: float(getattr(scenario, key)) for key in MOCAP_KEYS},
        seed=int(scenario.seed % 2**31),
        max_linear_speed=top_v,
        max_angular_speed=top_turn,
        wheel_base=float(scenario.wheel_base),
        wheel_max_speed=top_v,
        arena=[float(v) for v in scenario.arena] if scenario.arena else [],
        robot_radius=float(scenario.robot_radius),
    )


def overrides(values: dict) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


class TrueState:
    """Samples the simulated robots' and sheep's true positions (not the noisy frames)."""

    def __init__(
        self,
        vicon: MockVicon,
        shepherd: SheepSimulator,
        n_sheep: int,
        n_dogs: int,
        robot_sheep: bool,
    ) -> None:
        self.vicon, self.shepherd = vicon, shepherd
        self.n, self.m, self.robot_sheep = n_sheep, n_dogs, robot_sheep
        self.samples: list = []

    def sample(self, t: float) -> None:
        poses = self.vicon.poses
        dogs = poses[: self.m, :2].copy()
        sheep = (
            poses[self.m : self.m + self.n, :2] if self.robot_sheep else self.shepherd.xs
        ).copy()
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


#: Slowest --realtime-factor: a tenth of real time (below it a run looks like a hang).
MIN_REALTIME_FACTOR = 0.1


def run_arena(
    scenario: Scenario,
    realtime_factor: float = math.inf,
    context: Context | None = None,
    step: float = 0.005,
    bag: Path | None = None,
) -> ArenaResult:
    """Run the three nodes on ``scenario`` for its duration in simulated time.

    The metrics are those of the true simulated states; ``foreign_publishers``
    lists topics on which publishers outside this run were seen.  ``bag``: a new
    folder for a rosbag2 (MCAP) of every topic.
    """
    own = context is None
    if own:
        context = Context()
        rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes: list = []  # filled as they are made, so a failed start destroys what it made
    try:
        run = _Run(scenario, context, executor, bag, nodes)
        wall, foreign = run.spin(scenario.duration, step, realtime_factor)
        traj, metrics = run.measure(foreign)
        for controller in run.controllers:
            controller.on_shutdown()
        return ArenaResult(traj, metrics, wall)
    finally:
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)


class _Run:
    """The nodes of one herding_sim run on one executor, the clock that drives them and
    the true states sampled from the simulators."""

    def __init__(
        self,
        scenario: Scenario,
        context,
        executor,
        bag: Path | None,
        nodes: list,
        controllers: bool = True,
    ) -> None:
        self.scenario, self.executor = scenario, executor
        self.params = params = node_parameters(scenario)
        self.nodes = nodes
        self.vicon = self._add(
            MockVicon(context=context, parameter_overrides=overrides(params['mock_vicon']))
        )
        self.shepherd = self._add(
            SheepSimulator(
                context=context, parameter_overrides=overrides(params['sheep_simulator'])
            )
        )
        # controllers=False: the dog_controllers run in processes of their own
        made = dog_controllers(scenario, params, context) if controllers else []
        self.controllers = [self._add(node) for node in made]
        self.clock_node = self._add(Node('herding_clock', context=context))
        self.clock_pub = self.clock_node.create_publisher(Clock, '/clock', 10)
        self.recorder = None
        if bag is not None:
            sim_time = [Parameter('use_sim_time', value=True)]
            self.recorder = BagRecorder(
                self._add(Node('herding_bag', context=context, parameter_overrides=sim_time)), bag
            )
            self.recorder.subscribe_all()
        self.truth = TrueState(
            self.vicon,
            self.shepherd,
            len(scenario.sheep),
            len(scenario.dogs),
            scenario.sheep_mode == 'robot',
        )

    def _add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin(
        self, duration: float, step: float, realtime_factor: float, on_step=None
    ) -> tuple[float, set]:
        """Simulated time in ``step`` s; (wall seconds, foreign publishers seen).
        ``on_step(t)`` runs after each step's callbacks (t in simulated seconds)."""
        record_every = max(1, int(round(1.0 / (RECORD_RATE * step))))
        start = time.perf_counter()
        foreign: set = set()
        for k in range(int(round(duration / step)) + 1):
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(int(round(k * step * 1e9)), 1_000_000_000)
            self.clock_pub.publish(msg)
            drain(self.executor)
            if k % record_every == 0:
                self.truth.sample(k * step)
            if on_step is not None:
                on_step(k * step)
            if k % 200 == 0:
                foreign |= foreign_publishers(self.clock_node, self.params)
            if math.isfinite(realtime_factor):
                ahead = k * step / realtime_factor - (time.perf_counter() - start)
                if ahead > 0:
                    time.sleep(ahead)
        if self.recorder is not None:
            self.recorder.close()
        return time.perf_counter() - start, foreign

    def true_trajectory(self) -> Trajectory:
        """The sampled true states and the bodies' contacts of the run so far."""
        sc = self.scenario
        m, n = len(sc.dogs), len(sc.sheep)
        traj = _trajectory(self.truth.samples, n, m)
        traj.contacts = class_counts(
            self.vicon.bodies, np.arange(m), m + np.arange(n) if sc.sheep_mode == 'robot' else []
        )
        return traj

    def measure(self, foreign: set):
        """(trajectory, metrics) of the true states; a run without a command is 'no control'."""
        sc, controller = self.scenario, self.controllers[0]
        traj = self.true_trajectory()
        failures = sum(c.failures for c in self.controllers)
        commanded = min(c.ticks - c.stale_ticks - c.failures for c in self.controllers)
        if traj.error is None and commanded <= 0:
            traj.error = (
                f'no control: the dogs got no command in {controller.ticks} ticks '
                f'({controller.stale_ticks} with stale or missing poses)'
            )
        metrics = outcome_metrics(sc, traj, failures, 0.0)
        metrics.update(
            controller_ticks=controller.ticks,
            stale_ticks=controller.stale_ticks,
            samples=len(self.truth.samples),
            foreign_publishers=sorted(foreign),
            bag_messages=self.recorder.count if self.recorder else None,
        )
        traj.metrics = metrics
        return traj, metrics


def dog_controllers(scenario: Scenario, params: dict, context) -> list:
    """One dog_controller for the team, or with a team kind one per dog (each in the
    dog's namespace, commanding that dog alone and talking on the team topic)."""
    base = params['dog_controller']
    if controller_kind(scenario.controller).team is None:
        return [DogController(context=context, parameter_overrides=overrides(base))]
    return [
        DogController(
            context=context,
            namespace=name,
            parameter_overrides=overrides({**base, 'controlled_dogs': [name]}),
        )
        for name in base['dog_names']
    ]


def foreign_publishers(node: Node, params: dict) -> set:
    """Topics of this run with more publishers than the run itself has (another graph)."""
    ours = {'/clock': 1}
    for name in params['mock_vicon']['robot_names']:
        ours[topic_for('/vicon/{name}/{name}', name)] = 1
    if params['sheep_simulator']['mode'] == 'virtual':
        for name in params['sheep_simulator']['sheep_names']:
            ours[topic_for('/vicon/{name}/{name}', name)] = 1
    for name in params['dog_controller']['dog_names']:
        ours[topic_for('/{name}/cmd_vel', name)] = 1
    return {t for t, count in ours.items() if node.count_publishers(t) > count}


def _trajectory(samples, n, m) -> Trajectory:
    if not samples:
        empty = np.zeros((1, n, 2)) * np.nan
        return Trajectory(
            np.zeros(1),
            empty,
            np.zeros((1, m, 2)) * np.nan,
            np.zeros((0, m, 2)),
            error='no poses were recorded',
        )
    t = np.array([s[0] for s in samples])
    sheep = np.stack([s[1] for s in samples])
    dogs = np.stack([s[2] for s in samples])
    vel = np.diff(dogs, axis=0) * RECORD_RATE
    return Trajectory(t, sheep, dogs, vel)


def write_csv(path: Path, traj: Trajectory) -> Path:
    """All recorded true positions: t, sheep{i}_x, sheep{i}_y, ..., dog{k}_x, dog{k}_y."""
    n, m = traj.sheep.shape[1], traj.dogs.shape[1]
    header = (
        ['t']
        + [f'sheep{i + 1}_{c}' for i in range(n) for c in 'xy']
        + [f'dog{k + 1}_{c}' for k in range(m) for c in 'xy']
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for t, s, d in zip(traj.times, traj.sheep, traj.dogs):
            w.writerow([f'{t:.3f}', *np.round(s.ravel(), 5), *np.round(d.ravel(), 5)])
    return path


def isolate() -> None:
    """This process's ROS graph discovers no other process (set before rclpy.init)."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog='herding_sim', description=__doc__.split('\n')[0])
    parser.add_argument(
        '--scenario', default=None, help='scenario YAML (default: the embedded arena scenario)'
    )
    parser.add_argument(
        '--realtime-factor',
        type=float,
        default=1.0,
        help='simulated seconds per wall second; inf = as fast as possible',
    )
    parser.add_argument('--out', default='herding_sim_out', help='folder for PNG and CSV')
    parser.add_argument(
        '--check',
        action='store_true',
        help=f'exit {EXIT_LOST} when a sheep breached or a dog collided',
    )
    parser.add_argument(
        '--bag',
        metavar='DIR',
        default=None,
        help='record every topic into a new rosbag2 folder (MCAP)',
    )
    parser.add_argument(
        '--visible',
        action='store_true',
        help='let other processes (RViz, Foxglove) discover this run; it then '
        'refuses to report an outcome if foreign publishers appear',
    )
    for key, kind in FLAG_KEYS.items():
        parser.add_argument(
            '--' + key.replace('_', '-'),
            dest=key,
            default=None,
            metavar=kind.__name__.upper(),
            help=f'override the scenario key {key} (none for off)',
        )
    parser.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='override any scenario key (YAML value), e.g. --set mocap_drop=0.1',
    )
    return parser


def scenario_from_args(parser, args) -> Scenario:
    """The scenario file (or the default arena) with every flag applied; exit 2 if bad."""
    try:
        scenario = load_scenario(args.scenario) if args.scenario else default_arena()
    except (OSError, ValueError, yaml.YAMLError) as exc:
        parser.error(f'--scenario: {exc}')
    changes = {}
    for key, kind in FLAG_KEYS.items():
        text = getattr(args, key)
        if text is None:
            continue
        if text.lower() in ('none', 'null', 'off') and kind is float:
            changes[key] = None
            continue
        try:
            changes[key] = kind(text)
        except ValueError:
            parser.error(f'--{key.replace("_", "-")}: expected {kind.__name__}, got {text!r}')
    try:
        return scenario.with_(**changes).with_sets(args.set)
    except ValueError as exc:
        parser.error(str(exc))


def report(scenario: Scenario, result: ArenaResult) -> dict:
    """Print the run's outcome for a person, line by line; its metrics (with the head start)."""
    m = result.metrics
    print(
        f'scenario {scenario.name}: {len(scenario.sheep)} sheep, {len(scenario.dogs)} dogs, '
        f'{scenario.duration:g} s simulated in {result.wall_time:.1f} s wall'
    )
    if m['recovered_at'] != 0.0:
        print(
            '  sheep started on the wrong side: '
            + (
                f'all out at t = {m["recovered_at"]:.2f} s'
                if m['recovered_at'] is not None
                else 'NOT all out by the end'
            )
            + f' (limit {scenario.recovery_limit:g} s)'
        )
    print(
        f'  breach: {"NO" if m["success"] else "YES"}'
        + (f' (first at t = {m["breach_time"]:.2f} s)' if m['breach_time'] is not None else '')
    )
    for i, c in enumerate(m['closest_per_zone']):
        print(f'  closest approach to zone/pen {i}: {c:+.3f} m from its boundary')
    print(
        f'  closest dog-sheep distance: {m["closest_dog_sheep"]:.3f} m'
        + (' (COLLISION)' if m['collided'] else '')
    )
    for pair in ('dog_dog', 'sheep_sheep'):
        if m[f'closest_{pair}'] is not None:
            print(f'  closest {pair.replace("_", "-")} distance: {m[f"closest_{pair}"]:.3f} m')
    print(
        '  contacts: '
        + ', '.join(f'{k[9:].replace("_", "-")} {m[k]}' for k in CONTACT_KEYS)
        + (' (COLLISION: a dog touched something)' if m['collided'] else '')
    )
    print(f'  largest dog speed: {m["max_dog_speed"]:.3f} m/s (true states)')
    print(f'  QP failures: {m["qp_failures"]} of {m["controller_ticks"]} ticks')
    if m['error'] is not None:
        print(f'  NOT A RESULT: {m["error"]}')
    lead = head_start(scenario)
    m['head_start'] = lead if math.isfinite(lead) else None  # JSON has no infinity
    print(
        "  dogs' head start: "
        + (
            'the flock, undisturbed, breaches nothing'
            if m['head_start'] is None
            else f"{lead:+.2f} s ({'some' if lead >= 0 else 'no'} dog can reach the flock's way in first)"
        )
    )
    return m


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.realtime_factor >= MIN_REALTIME_FACTOR:
        parser.error(
            f'--realtime-factor must be >= {MIN_REALTIME_FACTOR:g} (inf for as fast as '
            f'possible), got {args.realtime_factor!r}'
        )
    scenario = scenario_from_args(parser, args)
    out = Path(args.out)
    require_writable(parser, '--out', out)  # before the run, so its outcome is never lost
    if args.bag and Path(args.bag).exists():
        parser.error(f'--bag {args.bag}: already exists (rosbag2 writes a new folder)')
    if not args.visible:
        isolate()
    try:
        result = run_arena(scenario, args.realtime_factor, bag=Path(args.bag) if args.bag else None)
    except ValueError as exc:
        parser.error(str(exc))
    from herding_ros.sim.plotting import plot_trajectory

    png = plot_trajectory(scenario, result.trajectory, out / f'{scenario.name}.png')
    csv_path = write_csv(out / f'{scenario.name}.csv', result.trajectory)
    m = report(scenario, result)
    print(f'  picture: {png}\n  positions: {csv_path}')
    print(json.dumps({k: v for k, v in m.items()}, default=str))
    if m['foreign_publishers']:
        print(
            f'herding_sim: foreign publishers on {m["foreign_publishers"]}: another ROS graph '
            'shares this domain, so this outcome is not trustworthy (run without --visible, '
            'or choose another ROS_DOMAIN_ID)',
            file=sys.stderr,
        )
        return 3
    if m['error'] is not None:
        return EXIT_LOST if args.check else 1
    if args.check and (not m['success'] or m['collided']):
        return EXIT_LOST
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
