"""ROS parameters generated from the core's dataclasses: one name, default and range each.

dog_controller declares one parameter per ``ControlSpec`` field and one
``practical.<field>`` per ``PracticalSettings`` field; herding_sim turns a
Scenario into the same parameters with ``spec_parameters``.  ROS parameters
cannot be None or nested, so "off" is written 0 and discs are flat
[x, y, r, x, y, r, ...] lists; p1 and p2 take a number or the string 'auto'.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from herding_ros.control.practical import PracticalSettings
from herding_ros.control.predictive import PredictiveSettings
from herding_ros.control.registry import ControlSpec, spec_fields
from herding_ros.control.settings import discs, point
from herding_ros.core.barriers import check_bounds
from herding_ros.nodes.messages import declare

#: The node parameter of a ControlSpec field whose name says more on a live robot: the
#: adaptive controller is switched on by ``estimate_model`` (the estimator runs on the
#: live poses, the controller uses its estimate, /diagnostics reports it).
PARAMETER_NAMES = {'adaptive': 'estimate_model'}


def parameter_name(field_name: str) -> str:
    """The ROS parameter of a ControlSpec field (its own name but for PARAMETER_NAMES)."""
    return PARAMETER_NAMES.get(field_name, field_name)


def _default(f: dataclasses.Field):
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _description(f: dataclasses.Field, extra: str = '') -> str:
    unit = f.metadata.get('unit')
    return f.metadata.get('doc', f.name) + (f' [{unit}]' if unit else '') + extra


def _declare_auto(node: Node, f: dataclasses.Field):
    """A gain that is a number or 'auto' (dynamic typing; field_value checks the value)."""
    desc = ParameterDescriptor(description=_description(f), dynamic_typing=True)
    try:
        return node.declare_parameter(f.name, 'auto', desc).value
    except ParameterException as exc:
        raise ValueError(f'parameter {f.name}: {exc}') from None


def ros_form(f: dataclasses.Field) -> str:
    """How a settings field travels as a ROS parameter, read from its metadata:
    'discs' (a flat [x, y, r, ...] list), 'vector' (a list of numbers, [] = none),
    'auto' (a number or the string 'auto'), 'optional' (a number, 0 = none),
    'number', 'integer' or 'value' (a word or a flag, as it is)."""
    meta = f.metadata
    lo = meta.get('range', (None, None))[0]
    if meta.get('parse') is discs:
        return 'discs'
    if meta.get('parse') in (point, check_bounds):
        return 'vector'
    if lo is None or meta.get('choices') is not None:
        return 'value'
    if meta.get('auto'):
        return 'auto'
    if meta.get('optional'):
        return 'optional'
    return 'integer' if meta.get('integer') else 'number'


def declare_field(node: Node, f: dataclasses.Field):
    """Declare the parameter of one ControlSpec field; its value as the field takes it.

    The ROS type of each field is chosen by ``ros_form``; ``field_value`` converts the
    value, the same way for start-up and for live changes.
    """
    default = _default(f)
    lo, hi = f.metadata.get('range', (None, None))
    form = ros_form(f)
    if f.name in PARAMETER_NAMES:
        raw = declare(node, parameter_name(f.name), default, _description(f))
    elif form == 'discs':
        flat = [float(v) for disc in default for v in disc]
        raw = declare(node, f.name, flat, _description(f))
    elif form == 'vector':
        extra = ' ([] = none)' if f.metadata.get('optional') else ''
        raw = declare(node, f.name, [float(v) for v in default or ()], _description(f, extra))
    elif form == 'auto':
        raw = _declare_auto(node, f)
    elif form == 'optional':
        raw = declare(node, f.name, 0.0, _description(f, ' (0 = off)'), 0.0, hi)
    elif form == 'number':
        raw = declare(node, f.name, float(default), _description(f), lo, hi)
    else:
        raw = declare(node, f.name, default, _description(f))
    return field_value(f.name, raw)


def declare_number(node: Node, f: dataclasses.Field) -> float:
    """Declare a number field of any settings dataclass (a Scenario's ``mocap_*``) under its
    own name, with its default, description and range from the field."""
    lo, hi = f.metadata.get('range', (None, None))
    return float(declare(node, f.name, float(_default(f)), _description(f), lo, hi))


def field_value(name: str, value):
    """A ROS parameter value as the ControlSpec field ``name`` takes it (for live changes).

    The same conversions as at start-up: flat discs, [] for none, 0 for "off", 'auto'
    gains; the ControlSpec built from the result validates the rest (``admit``).
    """
    f = next((f for f in spec_fields() if f.name == name), None)
    if f is None:
        raise ValueError(f'{name} is not a controller parameter')
    form = ros_form(f)
    if form == 'discs':
        return discs(f'parameter {name}', [float(v) for v in value])
    if form == 'vector':
        return tuple(float(v) for v in value) if len(value) else None
    if form == 'auto' and value == 'auto':
        return value
    if form in ('auto', 'optional', 'number'):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            extra = "'auto' or " if form == 'auto' else ''
            raise ValueError(f'parameter {name} must be {extra}a number, got {value!r}')
        return None if form == 'optional' and value == 0 else float(value)
    return value


#: ControlSpec fields that are mappings of a settings dataclass: ROS ``<field>.<name>``.
NESTED = {'practical': PracticalSettings, 'predictive': PredictiveSettings}


def nested_value(group: str, key: str, value):
    """A ``<group>.<key>`` ROS value as the settings field takes it: 0 is "none" for a
    field whose default is None (ROS has no None), the same at start-up and live."""
    f = NESTED[group].__dataclass_fields__.get(key)
    if f is not None and f.metadata.get('optional') and value == 0:
        return None
    return value


def declare_nested(node: Node, field_name: str) -> dict:
    """``<field>.<name>`` for every field of its settings class (a mapping in YAML).

    The same names and defaults as the study's ``practical:`` / ``predictive:`` config,
    so a setting measured in the Monte Carlo study is set on the robots by that name.
    """
    cls = NESTED[field_name]
    values = {}
    for f in dataclasses.fields(cls):
        raw = declare(
            node,
            f'{field_name}.{f.name}',
            0.0 if f.default is None else f.default,
            f'{field_name} controller: {f.metadata.get("doc", f.name)}'
            + (' (0 = none)' if f.metadata.get('optional') else ''),
        )
        values[f.name] = nested_value(field_name, f.name, raw)
    try:
        cls(**values)
    except ValueError as exc:
        raise ValueError(f'parameter {field_name}.*: {exc}') from None
    return values


def _ros_values(values: dict):
    """(name, value) pairs with None written as ROS writes "none": 0."""
    return ((k, 0.0 if v is None else v) for k, v in values.items())


def parameter_table() -> list:
    """(ROS name, default, meaning) of every ControlSpec parameter, for a node's ``--help``."""
    return [(parameter_name(f.name), _default(f), _description(f)) for f in spec_fields()]


def declare_spec(node: Node, names: Iterable[str] | None = None) -> dict:
    """Declare the parameters of ControlSpec fields ``names`` (default: all); their values."""
    wanted = None if names is None else set(names)
    values = {}
    for f in spec_fields():
        if wanted is not None and f.name not in wanted:
            continue
        values[f.name] = (
            declare_nested(node, f.name) if f.name in NESTED else declare_field(node, f)
        )
    return values


def spec_parameters(spec: ControlSpec, names: Iterable[str] | None = None) -> dict:
    """The parameter values that declare_spec reads back as ``spec`` (for herding_sim)."""
    wanted = None if names is None else set(names)
    out = {}
    for f in spec_fields():
        if wanted is not None and f.name not in wanted:
            continue
        value = getattr(spec, f.name)
        form = ros_form(f)
        if form == 'discs':
            out[f.name] = [float(v) for disc in value for v in disc]
        elif form == 'vector':
            out[f.name] = [float(v) for v in value or ()]
        elif f.name in NESTED:
            out.update(
                {
                    f'{f.name}.{k}': v
                    for k, v in _ros_values(dataclasses.asdict(NESTED[f.name].from_dict(value)))
                }
            )
        elif value is None:
            out[f.name] = 0.0
        elif form == 'integer':
            out[f.name] = int(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f.name] = float(value)
        else:
            out[parameter_name(f.name)] = value
    return out
