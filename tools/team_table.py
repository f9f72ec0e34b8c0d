"""One dog_controller process per dog on the simulated table, one of them killed mid-run.

    .venv/bin/python tools/team_table.py [--scenario config/team_5v5.yaml]
        [--kill dog3] [--kill-at 10] [--duration S] [--domain N]

mock_vicon (every robot, its wheels, the walls, motion capture with noise, latency and
dropped frames) and sheep_simulator (driving the sheep robots) run here on simulated
time at real speed; each dog's dog_controller is an operating-system process of its
own (``python -m herding_ros.nodes.dog_controller``, the dog's namespace,
``controlled_dogs: [dogK]``), as on a table where every robot runs its controller.
At ``--kill-at`` simulated seconds the process of ``--kill`` gets SIGTERM (``--kill
none``: no kill).  Prints the outcome from the true states, what the killed dog did
afterwards, whether each other dog kept commanding and named its lost teammate, and
every process's exit code; exit 1 if any of those checks fails.

The processes find each other on ``--domain`` (default: from this process's id) with
discovery on this host only; a foreign publisher on the run's topics (another graph
on that domain) makes the outcome untrustworthy and the tool exits 3.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: Wall seconds the dog processes get to start (imports, compiled rows) before the clock runs.
START_TIMEOUT = 180.0
#: A killed dog may still move this long after its signal (last command in flight) [s].
SETTLE = 0.5


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--scenario', default='config/team_5v5.yaml')
    p.add_argument('--kill', default='dog3', help="a dog's name, or none")
    p.add_argument('--kill-at', type=float, default=10.0, help='simulated seconds')
    p.add_argument(
        '--duration', type=float, default=None, help="simulated seconds (the scenario's)"
    )
    p.add_argument('--domain', type=int, default=None, help='ROS_DOMAIN_ID (0-232)')
    return p.parse_args(argv)


def params_file(folder: Path, name: str, base: dict) -> Path:
    """dog ``name``'s parameters (empty lists left at the node's empty defaults)."""
    values = {k: v for k, v in base.items() if not (isinstance(v, list) and not v)}
    values['controlled_dogs'] = [name]
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump({f'/{name}/dog_controller': {'ros__parameters': values}}))
    return path


def start(names: list[str], base: dict, folder: Path) -> dict:
    processes = {}
    for name in names:
        cmd = [sys.executable, '-m', 'herding_ros.nodes.dog_controller', '--ros-args']
        cmd += ['-r', f'__ns:=/{name}', '--params-file', str(params_file(folder, name, base))]
        log = open(folder / f'{name}.log', 'w')
        processes[name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), log)
    return processes


def main(argv=None) -> int:
    args = parse(argv)
    domain = args.domain if args.domain is not None else 20 + os.getpid() % 80
    if not 0 <= domain <= 232:
        print(f'team_table: --domain must be in 0..232, got {domain}', file=sys.stderr)
        return 2
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from herding_ros.nodes.herding_sim import _Run, drain
    from herding_ros.sim.outcome import outcome_metrics
    from herding_ros.sim.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario)
        if args.duration is not None:
            scenario = scenario.with_(duration=args.duration)
    except (OSError, ValueError) as exc:
        print(f'team_table: {exc}', file=sys.stderr)
        return 2
    names = [f'dog{k + 1}' for k in range(len(scenario.dogs))]
    if args.kill != 'none' and args.kill not in names:
        print(f'team_table: --kill {args.kill!r} is not one of {names}', file=sys.stderr)
        return 2
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes: list = []
    folder = Path(tempfile.mkdtemp(prefix='team_table_'))
    processes: dict = {}
    try:
        run = _Run(scenario, context, executor, None, nodes, controllers=False)
        commands = {name: [] for name in names}
        clock = {'t': 0.0}
        for name in names:
            run.clock_node.create_subscription(
                Twist,
                f'/{name}/cmd_vel',
                lambda msg, n=name: commands[n].append((clock['t'], msg.linear.x, msg.angular.z)),
                10,
            )
        processes = start(names, run.params['dog_controller'], folder)
        waited = time.perf_counter()
        while any(run.clock_node.count_publishers(f'/{n}/cmd_vel') < 1 for n in names):
            if time.perf_counter() - waited > START_TIMEOUT:
                print(f'team_table: the dog processes did not start (logs in {folder})')
                return 1
            drain(executor)
            time.sleep(0.05)
        killed_at = None

        def on_step(t: float) -> None:
            nonlocal killed_at
            clock['t'] = t
            if args.kill != 'none' and killed_at is None and t >= args.kill_at:
                processes[args.kill][0].send_signal(signal.SIGTERM)
                killed_at = t

        wall, foreign = run.spin(scenario.duration, 0.005, 1.0, on_step)
        traj = run.true_trajectory()
        metrics = outcome_metrics(scenario, traj, 0, 0.0)
    finally:
        for process, _ in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes = {}
        for name, (process, log) in processes.items():
            try:
                codes[name] = process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                codes[name] = 'killed (no exit within 30 s)'
            log.close()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return report(scenario, args, names, metrics, traj, commands, killed_at, codes, foreign, folder)


def report(scenario, args, names, metrics, traj, commands, killed_at, codes, foreign, folder):
    ok = True
    print(
        f'{scenario.name}: {len(scenario.sheep)} sheep, {len(names)} dog processes, '
        f'{scenario.duration:g} s at real speed; logs in {folder}'
    )
    margin = metrics['closest_zone_margin']
    print(
        f'  held: {"yes" if metrics["success"] else "NO"} (closest zone margin {margin:+.3f} m), '
        f'dog contacts: {"YES" if metrics["collided"] else "none"}'
    )
    ok &= bool(metrics['success']) and not metrics['collided'] and metrics['error'] is None
    if metrics['error'] is not None:
        print(f'  NOT A RESULT: {metrics["error"]}')
    if killed_at is not None:
        k = names.index(args.kill)
        after = traj.times >= killed_at + SETTLE
        moved = float(np.ptp(traj.dogs[after, k], axis=0).max()) if after.any() else math.nan
        last = commands[args.kill][-1] if commands[args.kill] else None
        stopped = last is not None and last[1] == 0.0 and last[2] == 0.0
        print(
            f'  {args.kill} killed at {killed_at:.2f} s: last command '
            f'{"zero" if stopped else last}, moved {moved:.4f} m after {SETTLE:g} s more'
        )
        ok &= stopped and moved < 0.01
        for name in names:
            if name == args.kill:
                continue
            late = [c for c in commands[name] if c[0] > killed_at + SETTLE]
            driving = sum(1 for c in late if c[1] != 0.0 or c[2] != 0.0)
            log = (folder / f'{name}.log').read_text()
            named = f'teammate {args.kill} silent for more than' in log
            print(
                f'  {name}: {len(late)} commands after the kill, {driving} of them moving; '
                f'named {args.kill} lost: {"yes" if named else "NO"}'
            )
            ok &= len(late) > 0 and named
    print('  exit codes: ' + ', '.join(f'{n} {c}' for n, c in codes.items()))
    ok &= all(c == 0 for c in codes.values())
    if foreign:
        print(f'team_table: foreign publishers on {sorted(foreign)}: choose another --domain')
        return 3
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
