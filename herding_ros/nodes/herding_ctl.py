"""herding_ctl: the operator's hands without a ``ros2`` CLI (the venv route has none).

    herding_ctl disable                  # every herding node on the graph stops its robots
    herding_ctl enable --namespace /lab  # only those under /lab
    herding_ctl status                   # each node's state, controller, rate, poses
    herding_ctl set dog_controller max_linear_speed 0.2

A herding node is one that offers ``~/enable`` (std_srvs/SetBool) and ``~/status``
(std_srvs/Trigger, a JSON message): dog_controller and sheep_simulator.  ``set``
goes through the node's own set-parameters service, so the node validates the value
exactly as it does at start-up and answers with its reason when it refuses.

Exit codes: 0 when every node answered yes, 1 when one refused or did not answer in
time, 2 on bad usage or when no herding node answers (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import rclpy
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.exceptions import InvalidServiceNameException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

from herding_ros.sim.scenario import read_yaml

#: How long discovery may take to show every node on a quiet network (s): DDS
#: announces a participant within a fraction of a second; a loaded Wi-Fi link is slower.
DISCOVERY = 5.0
SET_BOOL, TRIGGER = 'std_srvs/srv/SetBool', 'std_srvs/srv/Trigger'


class Client:
    """herding_ctl's node and the executor that spins it, in the context given."""

    def __init__(self, context: Context) -> None:
        self.node = rclpy.create_node(
            f'herding_ctl_{os.getpid()}', context=context, start_parameter_services=False
        )
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin_once(self, timeout: float) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def herding_nodes(
    ctl: Client, namespace: str, wait: float, settle: float, on_found=None
) -> list[str]:
    """Fully qualified names of the herding nodes under ``namespace``, sorted: found by
    their ``enable`` and ``status`` services within ``wait`` s, or once the list has not
    grown for ``settle`` s.  ``on_found(name)`` runs as soon as each one is seen."""
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    end, found, steady_since = time.monotonic() + wait, set(), time.monotonic()
    while time.monotonic() < end:
        ctl.spin_once(0.05)
        types = dict(ctl.node.get_service_names_and_types())
        now = {
            name[: -len('/enable')]
            for name, kinds in types.items()
            if name.endswith('/enable')
            and SET_BOOL in kinds
            and TRIGGER in types.get(name[: -len('/enable')] + '/status', [])
            and name.startswith(prefix + '/')
        }
        if now - found:
            for name in sorted(now - found):
                if on_found is not None:
                    on_found(name)
            found, steady_since = found | now, time.monotonic()
        elif found and time.monotonic() - steady_since > settle:
            break
    return sorted(found)


def _call(ctl: Client, srv_type, name: str, request, timeout: float):
    """The response of one service call, or None when it did not come in time."""
    client = ctl.node.create_client(srv_type, name)
    try:
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > end:
                return None
            ctl.spin_once(0.05)
        future = client.call_async(request)
        while not future.done() and time.monotonic() < end + timeout:
            ctl.spin_once(0.05)
        return future.result() if future.done() else None
    finally:
        ctl.node.destroy_client(client)


def _parameter(key: str, text: str) -> Parameter:
    """A Parameter whose type follows the text read as YAML (0.2 -> double, [1, 2] -> array)."""
    try:
        value = read_yaml(text)
    except yaml.YAMLError:
        value = text
    if isinstance(value, int) and not isinstance(value, bool):
        value = float(value)  # the herding nodes' numbers are doubles
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        value = [float(v) for v in value]
    if value is None or isinstance(value, dict):
        raise ValueError(f'value {text!r} of {key} is not a number, string, bool or list')
    return Parameter(key, value=value)


def _switch(ctl: Client, name: str, on: bool, timeout: float) -> bool:
    """Enable or disable one node; whether it said yes."""
    reply = _call(ctl, SetBool, f'{name}/enable', SetBool.Request(data=on), timeout)
    print(f'{name}: ' + (f'no answer within {timeout:g} s' if reply is None else reply.message))
    return reply is not None and reply.success


def _status(ctl: Client, names, timeout: float) -> int:
    code = 0
    for name in names:
        reply = _call(ctl, Trigger, f'{name}/status', Trigger.Request(), timeout)
        if reply is None:
            print(f'{name}: no answer within {timeout:g} s')
            code = 1
            continue
        try:
            info = json.loads(reply.message)
        except json.JSONDecodeError:
            info = {'state': reply.message}
        print(f'{name}: {info.pop("state", "?")}')
        for key, value in info.items():
            if key != 'node':
                print(f'    {key}: {value}')
    return code


def _set(ctl: Client, target: str, key: str, text: str, timeout: float, namespace: str) -> int:
    name = (
        target
        if target.startswith('/')
        else ('/' + namespace.strip('/') if namespace.strip('/') else '') + '/' + target
    )
    param = _parameter(key, text)
    request = SetParameters.Request(parameters=[param.to_parameter_msg()])
    try:
        reply = _call(ctl, SetParameters, f'{name}/set_parameters', request, timeout)
    except InvalidServiceNameException:
        raise ValueError(f'{target!r} is not a node name') from None
    if reply is None:
        print(
            f'herding_ctl: no node {name} answers (is it running, on this ROS_DOMAIN_ID?)',
            file=sys.stderr,
        )
        return 2
    result = reply.results[0]
    if not result.successful:
        print(f'{name}: {key} refused: {result.reason}')
        return 1
    print(f'{name}: {key} = {param.value!r}')
    return 0


def _options(p: argparse.ArgumentParser, suppress: bool) -> None:
    """--namespace and --timeout, before or after the command (after: no default, so
    they do not overwrite the ones given before)."""
    p.add_argument(
        '--namespace',
        default=argparse.SUPPRESS if suppress else '/',
        help='only nodes under this namespace',
    )
    p.add_argument(
        '--timeout',
        type=float,
        default=argparse.SUPPRESS if suppress else DISCOVERY,
        help='seconds to wait for discovery and for each answer',
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='herding_ctl', description=__doc__.split('\n\n')[0])
    _options(p, suppress=False)
    sub = p.add_subparsers(dest='command', required=True)
    for name, text in (
        ('enable', 'let every herding node command its robots'),
        ('disable', "stop every herding node's robots (zero now)"),
        ('status', "each node's state, controller, rate, poses, diagnostic"),
    ):
        _options(sub.add_parser(name, help=text), suppress=True)
    s = sub.add_parser('set', help='set one parameter of one node (validated by the node)')
    _options(s, suppress=True)
    s.add_argument('node')
    s.add_argument('key')
    s.add_argument('value')
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if not args.timeout > 0 or args.timeout > 600:
        print(f'herding_ctl: --timeout must be in (0, 600] s, got {args.timeout}', file=sys.stderr)
        return 2
    context = Context()  # its own: a caller's context is left alone
    rclpy.init(args=[], context=context)
    ctl = Client(context)
    try:
        return _run(ctl, args)
    except BrokenPipeError:  # the reader went away (| head): nothing left to say
        return 0
    finally:
        ctl.close()
        rclpy.try_shutdown(context=context)


def _run(ctl: Client, args) -> int:
    """The command of ``args``: its exit code."""
    if args.command == 'set':
        try:
            return _set(ctl, args.node, args.key, args.value, args.timeout, args.namespace)
        except ValueError as exc:
            print(f'herding_ctl: {exc}', file=sys.stderr)
            return 2
    answers = []
    if args.command == 'disable':
        # Each node is stopped the moment it is seen, and discovery runs its whole time:
        # a node that shows up late must not keep driving its robots.
        names = herding_nodes(
            ctl,
            args.namespace,
            args.timeout,
            args.timeout,
            lambda name: answers.append(_switch(ctl, name, False, args.timeout)),
        )
    else:
        names = herding_nodes(ctl, args.namespace, args.timeout, 1.0)
    if not names:
        print(
            f'herding_ctl: no herding node answers under {args.namespace!r} '
            f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})',
            file=sys.stderr,
        )
        return 2
    if args.command == 'status':
        return _status(ctl, names, args.timeout)
    if args.command == 'enable':
        answers = [_switch(ctl, name, True, args.timeout) for name in names]
    return 0 if all(answers) else 1


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
