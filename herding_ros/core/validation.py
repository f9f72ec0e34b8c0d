"""Input checks shared by the core: every bad input gets an error that names it.

A controller that silently accepts a NaN position hands a NaN velocity to a
robot; these helpers turn such inputs into ValueErrors at the boundary.
"""

from __future__ import annotations

import math
from dataclasses import field, fields
from typing import Any, Callable

import numpy as np

#: No second spelling of None (see ``setting``'s ``off``).
_NOTHING = object()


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
    optional: bool = False,
    auto: bool = False,
    off: Any = _NOTHING,
    open_lo: bool = False,
    open_hi: bool = False,
    parse: Callable[[str, Any], Any] | None = None,
):
    """A settings dataclass field carrying its documentation, unit and what it admits,
    so that each rule is written once, here, and read by ``check_settings``, the ROS
    parameters and docs/vocabulary.md alike.

    A field admits one of: ``choices`` (words, or ``(True, False)`` for a flag); a
    number in [``lo``, ``hi``] (``open_lo`` / ``open_hi`` exclude an end; ``integer``:
    whole numbers only); or whatever ``parse(name, value)`` returns (discs, points,
    bounds).  ``optional``: None is a value (off, no cap, chosen elsewhere: the doc says
    which), and ``off`` a second spelling of it (0 where ROS cannot hold None);
    ``auto``: the word 'auto' (chosen at run time).
    """
    meta = {
        'doc': doc,
        'unit': unit,
        'range': (lo, hi),
        'open': (open_lo, open_hi),
        'choices': choices,
        'integer': integer,
        'optional': optional or off is not _NOTHING,
        'auto': auto,
        'off': off,
        'parse': parse,
    }
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def span(meta) -> str:
    """The numbers a field admits, as the docs print them: '[0, 1)', '(0, 100]'."""
    lo, hi = meta.get('range', (None, None))
    if lo is None:
        return ''
    open_lo, open_hi = meta.get('open', (False, False))
    return f'{"(" if open_lo else "["}{lo:g}, {hi:g}{")" if open_hi else "]"}'


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _is_off(meta, value) -> bool:
    """Whether ``value`` is the field's second spelling of None (0, or [] for a list)."""
    off = meta.get('off', _NOTHING)
    if off is _NOTHING or isinstance(value, str):
        return False
    if _is_number(off):
        return _is_number(value) and value == off
    return hasattr(value, '__len__') and len(value) == len(off) == 0


def admit(meta, value, name: str):
    """``value`` as the field declared by ``meta`` holds it, or a ValueError naming it.

    The one path every setting takes, from Python, YAML, ``--set`` and ROS alike.
    """
    if value is None or _is_off(meta, value):
        if meta.get('optional'):
            return None
        raise ValueError(f'{name} must be set, got {value!r}')
    if meta.get('auto') and isinstance(value, str) and value == 'auto':
        return 'auto'
    choices = meta.get('choices')
    if choices is not None:
        flag = isinstance(choices[0], bool)  # True / False: a bool, not 1 / 0
        is_bool = isinstance(value, (bool, np.bool_))
        if flag != is_bool or value not in choices:
            words = ', '.join(map(str, choices))
            raise ValueError(
                f'{name} must be true or false, got {value!r}'
                if flag
                else f'{name} must be one of {words}, got {value!r}'
            )
        return bool(value) if flag else value
    if meta.get('parse') is not None:
        return meta['parse'](name, value)
    lo, hi = meta.get('range', (None, None))
    if lo is None:
        return value
    return _number(meta, value, name)


def _number(meta, value, name: str):
    """A number within the field's range, as an int or a float."""
    lo, hi = meta['range']
    open_lo, open_hi = meta.get('open', (False, False))
    integer = meta.get('integer')
    what = 'an integer' if integer else 'a number'
    extra = " or 'auto'" if meta.get('auto') else ''
    ok = _is_number(value) and math.isfinite(value)
    ok = ok and (lo < value if open_lo else lo <= value)
    ok = ok and (value < hi if open_hi else value <= hi)
    if not ok or (integer and int(value) != value):
        raise ValueError(f'{name} must be {what} in {span(meta)}{extra}, got {value!r}')
    return int(value) if integer else float(value)


def check_settings(obj, label: str = '') -> None:
    """Every field of the dataclass ``obj`` admitted by its ``setting`` (``admit``), and
    stored as admitted (floats, None for "off", parsed discs), frozen dataclasses too."""
    for f in fields(obj):
        if not f.metadata:
            continue
        name = f'{label} {f.name}'.strip()
        object.__setattr__(obj, f.name, admit(f.metadata, getattr(obj, f.name), name))
