"""The one ``main()`` every node shares: init, spin, clean shutdown, exit codes.

rclpy's default SIGINT handler shuts the context down before ``except
KeyboardInterrupt`` runs, so a last zero Twist could not be published.  We
initialise with ``SignalHandlerOptions.NO``, catch the interrupt ourselves, let
the node publish its final commands (``on_shutdown``), then shut down.

Every signal that ends a process and can be caught takes that path: SIGINT,
SIGTERM (kill, systemd, a launch system's escalation), SIGHUP (an ssh session or a
terminal closed), SIGQUIT, SIGUSR1 and SIGUSR2; SIGINT is handled even when the
parent started the node with it ignored (a script's background job).  While the
node spins, a signal only asks the spin loop to stop (no exception is thrown into
a running callback, which rclpy would report as FATAL); later signals are ignored,
so a second Ctrl-C or SIGTERM cannot interrupt the final zero commands.  SIGKILL
and a power cut cannot be caught: the robot side must stop on its own when its
commands stop (docs/hardware.md).
Exit codes: 0 on a normal stop or any of those signals, 2 on an invalid parameter.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Callable

import rclpy
import yaml
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

#: The signals that stop a node the way Ctrl-C does.
STOP_SIGNALS = tuple(
    getattr(signal, name)
    for name in ('SIGINT', 'SIGTERM', 'SIGHUP', 'SIGQUIT', 'SIGUSR1', 'SIGUSR2')
    if hasattr(signal, name)
)


class StopRequest:
    """The first stop signal's name; while the node spins it only sets this, before
    (construction) it raises KeyboardInterrupt so a long start can be cut short."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self.spinning = False

    def __call__(self, signum, frame) -> None:
        if self.signal is not None:  # a second signal: already stopping
            return
        self.signal = signal.Signals(signum).name
        if not self.spinning:
            raise KeyboardInterrupt(self.signal)


STOP = StopRequest()


def install_stop_signals() -> None:
    """Every signal of STOP_SIGNALS takes the shutdown path (see the module docstring)."""
    STOP.signal, STOP.spinning = None, False
    for sig in STOP_SIGNALS:
        signal.signal(sig, STOP)


def make_executor(context):
    """rclpy's EventsExecutor where this rclpy has it, else the SingleThreadedExecutor.

    With 120 robots at 100 Hz the SingleThreadedExecutor's own bookkeeping (waking,
    rebuilding the wait set, a Task per callback) took a whole core and delayed the
    control timer; the EventsExecutor does not (measured with benchmarks/node_scale.py
    --executor: docs/results/performance.md).
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until_stopped(node: Node, warn_after: float = 2.0) -> None:
    """Spin in short waits, so a stop signal ends the node promptly even when nothing is
    scheduled (on simulated time with no /clock, timers never fire), and say once in the log
    when the node runs on simulated time that is not coming."""
    executor = make_executor(node.context)
    executor.add_node(node)
    start, warned = time.monotonic(), False
    sim_time = node.get_parameter('use_sim_time').value
    STOP.spinning = STOP.signal is None
    while rclpy.ok(context=node.context) and STOP.signal is None:
        executor.spin_once(timeout_sec=0.1)
        if (
            sim_time
            and not warned
            and time.monotonic() - start > warn_after
            and node.get_clock().now().nanoseconds == 0
        ):
            node.get_logger().warning(
                'use_sim_time is true but no /clock message has arrived: '
                'nothing runs until simulated time starts'
            )
            warned = True


def _first_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split('\n')[:2]).strip()
    return text[:300]


def _params_files(argv: list[str]) -> list[str]:
    """The files given with ``--params-file`` after ``--ros-args``."""
    return [argv[k + 1] for k, a in enumerate(argv[:-1]) if a == '--params-file']


def _node_name(argv: list[str], name: str) -> str:
    """The node's name, as ``-r __node:=NAME`` may have remapped it."""
    for a in argv:
        if a.startswith('__node:=') or a.startswith('__name:='):
            return a.split(':=', 1)[1]
    return name


def check_params_files(argv: list[str], name: str) -> str | None:
    """None, or why a params file cannot be meant for this node: none of its sections is
    this node's (``/**``, ``name``, ``/name``, ``/ns/name``, ``/*/name``).  A misspelled
    section is otherwise ignored by ROS, and the node would drive on its defaults."""
    own = _node_name(argv, name)
    for path in _params_files(argv):
        try:
            with open(path) as fh:
                sections = yaml.safe_load(fh)
        except (OSError, yaml.YAMLError):
            continue  # rclpy reports it in its own words
        if not isinstance(sections, dict):
            return f'--params-file {path}: not a mapping of node sections'
        keys = [str(k) for k in sections]
        if not any(
            k.strip('/') == '**' or k.rstrip('/').split('/')[-1] in (own, '*') for k in keys
        ):
            return (
                f'--params-file {path} has no section for this node (found: '
                f'{", ".join(keys) or "none"}; expected {own}, /{own} or /**)'
            )
    return None


def print_help(name: str, doc: str, parameters: Callable[[], list] | None) -> None:
    """``--help``: what the node does and its parameters, without starting it."""
    print(
        f'usage: ros2 run herding_ros {name} [--ros-args -p NAME:=VALUE --params-file FILE ...]\n'
    )
    print((doc or '').strip() + '\n')
    if parameters is not None:
        print('parameters (docs/nodes.md, docs/vocabulary.md):')
        for pname, default, meaning in parameters():
            print(f'  {pname} (default {default!r}): {meaning}')


def run_node(
    factory: Callable[[], Node], name: str, args=None, parameters: Callable[[], list] | None = None
) -> int:
    """Build the node with ``factory`` and spin it until a stop signal or shutdown.

    ``--help`` / ``-h`` print the node's parameters and exit 0 before anything starts;
    a params file without a section for this node exits 2 naming what it holds.
    """
    argv = list(sys.argv[1:] if args is None else args)
    if '--help' in argv or '-h' in argv:
        print_help(name, sys.modules[factory.__module__].__doc__, parameters)
        return 0
    problem = check_params_files(argv, name)
    if problem:
        print(f'{name}: invalid arguments: {problem}', file=sys.stderr)
        return 2
    install_stop_signals()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # a missing or unreadable params file, bad ROS args
        print(f'{name}: invalid arguments: {_first_line(exc)}', file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        node = factory()
        spin_until_stopped(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, NameValidationException) as exc:
        print(f'{name}: invalid configuration: {_first_line(exc)}', file=sys.stderr)
        code = 2
    finally:
        STOP.spinning = True  # from here on, signals are ignored
        STOP.signal = STOP.signal or 'shutdown'
        if node is not None:
            if rclpy.ok() and hasattr(node, 'on_shutdown'):
                node.on_shutdown()
                if code == 0:
                    node.get_logger().info(
                        f'stopped ({STOP.signal}): {node.stop_summary()}'
                        if hasattr(node, 'stop_summary')
                        else f'stopped ({STOP.signal})'
                    )
            node.destroy_node()
        rclpy.try_shutdown()
    return code
