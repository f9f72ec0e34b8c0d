"""Ctrl-C sends a final zero Twist (separate process), and the closed arena loop holds."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Twist
from ros_helpers import RosHarness

from herding_ros.nodes.herding_sim import main as herding_sim_main
from herding_ros.nodes.herding_sim import run_arena
from herding_ros.sim.scenario import default_arena

ROOT = Path(__file__).resolve().parents[1]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a script's background job inherits it


@pytest.mark.parametrize(
    'sig, parent_ignores_sigint',
    [
        (signal.SIGINT, False),
        (signal.SIGTERM, False),
        (signal.SIGINT, True),
        (signal.SIGHUP, False),
        (signal.SIGQUIT, False),
        (signal.SIGUSR1, False),
        (signal.SIGUSR2, False),
        ('twice', False),
    ],
)
def test_stop_signals_send_final_zero_twist_and_exit_zero(monkeypatch, sig, parent_ignores_sigint):
    """Every catchable ending (SIGINT, SIGTERM, SIGHUP from a closed terminal, SIGQUIT,
    SIGUSR1/2, and SIGTERM twice) stops the robots (zero Twist acknowledged), exits 0,
    with no FATAL and no traceback, and says which dogs got their final zero."""
    twice = sig == 'twice'
    sig = signal.SIGTERM if twice else sig
    # Two processes: discovery must reach localhost, on a domain of this test's own.
    domain = str(60 + (os.getpid() + int(sig) + 7 * parent_ignores_sigint) % 40)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'herding_ros.nodes.dog_controller',
            '--ros-args',
            '-p',
            'sheep_names:=[s1]',
            '-p',
            'dog_names:=[d1]',
            '-p',
            'zones:=[0.0, 0.0, 0.3]',
            '-p',
            'control_rate:=20',
            '-p',
            'pose_timeout:=5.0',
            '-p',
            'p1:=3.0',
            '-p',
            'p2:=3.0',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_ignore_sigint if parent_ignores_sigint else None,
    )
    ros = RosHarness(sim_time=False)
    try:
        cmds = ros.collect(Twist, '/d1/cmd_vel')

        def publish():
            ros.publish_pose('s1', 0.35, 0.02)  # just outside the zone, heading in
            ros.publish_pose('d1', 0.9, 0.3, math.pi)

        def moving():
            return any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)

        assert ros.spin(60.0, until=moving, every=publish), (
            'controller never commanded a non-zero velocity'
        )
        proc.send_signal(sig)
        if twice:
            proc.send_signal(sig)
        deadline = time.monotonic() + 15
        while proc.poll() is None and time.monotonic() < deadline:
            ros.spin(0.05)
        ros.spin(0.5)
        code = proc.poll()
        if code is None:
            proc.kill()
        out = proc.communicate(timeout=30)[0]
        assert code == 0, out
        assert cmds[-1].linear.x == 0.0 and cmds[-1].angular.z == 0.0
        assert 'FATAL' not in out and 'Traceback' not in out, out
        assert f'stopped ({signal.Signals(sig).name}): final zero Twist sent to d1' in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
        ros.close()


def test_a_node_process_answers_its_enable_service_and_parameter_changes(monkeypatch):
    """The executor the nodes spin (runner.py) serves ~/enable and set_parameters."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import SetBool

    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(100 + os.getpid() % 40))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'herding_ros.nodes.dog_controller',
            '--ros-args',
            '-p',
            'sheep_names:=[s1]',
            '-p',
            'dog_names:=[d1]',
            '-p',
            'zones:=[0.0, 0.0, 0.3]',
            '-p',
            'control_rate:=20',
            '-p',
            'pose_timeout:=5.0',
            '-p',
            'p1:=3.0',
            '-p',
            'p2:=3.0',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    ros = RosHarness(sim_time=False)
    try:
        cmds = ros.collect(Twist, '/d1/cmd_vel')

        def publish():
            ros.publish_pose('s1', 0.35, 0.02)
            ros.publish_pose('d1', 0.9, 0.3, math.pi)

        assert ros.spin(
            60.0, until=lambda: any(c.linear.x or c.angular.z for c in cmds), every=publish
        )
        params = ros.node.create_client(SetParameters, '/dog_controller/set_parameters')
        assert ros.spin(30.0, until=params.service_is_ready, every=publish)
        request = SetParameters.Request(
            parameters=[Parameter('max_linear_speed', value=0.05).to_parameter_msg()]
        )
        future = params.call_async(request)
        assert ros.spin(30.0, until=future.done, every=publish)
        assert future.result().results[0].successful
        enable = ros.node.create_client(SetBool, '/dog_controller/enable')
        assert ros.spin(30.0, until=enable.service_is_ready, every=publish)
        future = enable.call_async(SetBool.Request(data=False))
        assert ros.spin(30.0, until=future.done, every=publish)
        assert future.result().success
        seen = len(cmds)
        assert ros.spin(30.0, until=lambda: len(cmds) > seen + 10, every=publish)
        assert all(c.linear.x == 0.0 and c.angular.z == 0.0 for c in cmds[seen + 2 :])
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        ros.close()


@pytest.mark.slow
def test_closed_loop_default_arena_keeps_sheep_out():
    """mock_vicon + sheep_simulator + dog_controller in one executor, real topics."""
    scenario = default_arena().with_(duration=12.0)
    result = run_arena(scenario)
    m = result.metrics
    assert m['samples'] > 0.9 * 12.0 * 50
    assert m['success'], m
    assert not m['collided'] and m['closest_zone_margin'] > 0
    assert m['qp_failures'] == 0 and m['stale_ticks'] <= 2


def test_herding_sim_cli_writes_picture_and_csv(tmp_path, capsys):
    code = herding_sim_main(['--duration', '2', '--realtime-factor', 'inf', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and 'breach' in out
    assert (tmp_path / 'arena.png').stat().st_size > 1000
    lines = (tmp_path / 'arena.csv').read_text().splitlines()
    assert lines[0].startswith('t,sheep1_x,sheep1_y') and len(lines) > 50
    # The report ends with the metrics as JSON, the dogs' head start included.
    from herding_ros.sim.head_start import head_start

    metrics = json.loads(out.strip().splitlines()[-1])
    expected = head_start(default_arena().with_(duration=2.0))
    assert 'head start' in out
    assert metrics['head_start'] == (pytest.approx(expected) if math.isfinite(expected) else None)


def test_herding_sim_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit) as exc:
        herding_sim_main(['--scenario', str(tmp_path / 'missing.yaml')])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        herding_sim_main(['--realtime-factor', '-1'])


def test_on_sim_time_without_a_clock_the_node_says_so_and_still_stops(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'herding_ros.nodes.dog_controller',
            '--ros-args',
            '-p',
            'sheep_names:=[s1]',
            '-p',
            'dog_names:=[d1]',
            '-p',
            'use_sim_time:=true',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    import threading

    guard = threading.Timer(120.0, proc.kill)  # bounds a hang, not a timing
    guard.start()
    try:
        lines = []
        for line in proc.stdout:  # waits on the log, not on a clock
            lines.append(line)
            if 'no /clock' in line:
                break
        assert any('no /clock' in line for line in lines), ''.join(lines)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    finally:
        guard.cancel()
        if proc.poll() is None:
            proc.kill()
