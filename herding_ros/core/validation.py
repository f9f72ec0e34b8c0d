"""Input checks shared by the core: every bad input gets an error that names it.

A controller that silently accepts a NaN position hands a NaN velocity to a
robot; these helpers turn such inputs into ValueErrors at the boundary.
"""

from __future__ import annotations

import math
from dataclasses import field, fields
from typing import Callable

import numpy as np


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return v


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and > 0."""
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return v


def check_nonnegative(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ValueError(f'{name} must be >= 0, got {value!r}')
    return v


def check_points(
    name: str, points, count: int | None = None, allow_empty: bool = False
) -> np.ndarray:
    """Return ``points`` as a float (k, 2) array, or raise naming what is wrong."""
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be an array of [x, y] rows, got {points!r}') from None
    if arr.ndim == 1 and arr.size == 2:
        arr = arr.reshape(1, 2)
    if arr.size == 0 and allow_empty:
        return arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f'{name} must have shape (k, 2), got {arr.shape}')
    if arr.shape[0] == 0 and not allow_empty:
        raise ValueError(f'{name} must hold at least one [x, y] row')
    if count is not None and arr.shape[0] != count:
        raise ValueError(f'{name} must have shape ({count}, 2), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0][0]
        raise ValueError(f'{name} row {bad} is not finite: {arr[bad].tolist()}')
    return arr


def settings_from_dict(cls, values: dict | None, label: str):
    """``cls(**values)`` for a settings dataclass, unknown keys refused by name."""
    values = dict(values or {})
    unknown = sorted(set(values) - set(cls.__dataclass_fields__))
    if unknown:
        raise ValueError(
            f'unknown {label} settings {unknown}; known: {sorted(cls.__dataclass_fields__)}'
        )
    return cls(**values)


def setting(
    default,
    doc: str,
    unit: str = '',
    lo: float | None = None,
    hi: float | None = None,
    factory: Callable | None = None,
    *,
    choices: tuple | None = None,
    integer: bool = False,
):
    """A settings dataclass field carrying its documentation, unit and what it admits
    (a range, a set of words, integers only): ``check_settings`` reads it, and so do the
    ROS parameters and docs/vocabulary.md, so each rule is written once, here."""
    meta = {'doc': doc, 'unit': unit, 'range': (lo, hi), 'choices': choices, 'integer': integer}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def check_settings(obj, label: str = '') -> None:
    """Every field of the dataclass ``obj`` within what its ``setting`` declares; a
    ValueError naming the first that is not.  None and 'auto' are fields' own sentinels
    (no cap, chosen at run time); a bool is not a number."""
    for f in fields(obj):
        meta, value = f.metadata, getattr(obj, f.name)
        name = f'{label} {f.name}'.strip()
        choices = meta.get('choices')
        if choices is not None:
            flag = isinstance(choices[0], bool)  # True / False: a bool, not 1 / 0
            if value not in choices or (flag and not isinstance(value, (bool, np.bool_))):
                raise ValueError(
                    f'{name} must be one of {", ".join(map(str, choices))}, got {value!r}'
                )
            continue
        lo, hi = meta.get('range', (None, None))
        if lo is None or hi is None or value is None or value == 'auto':
            continue
        if (
            isinstance(value, (bool, np.bool_))
            or not isinstance(value, (int, float))
            or not lo <= value <= hi
        ):
            raise ValueError(f'{name} must be a number in [{lo:g}, {hi:g}], got {value!r}')
        if meta.get('integer') and int(value) != value:
            raise ValueError(f'{name} must be an integer in [{lo:g}, {hi:g}], got {value!r}')
