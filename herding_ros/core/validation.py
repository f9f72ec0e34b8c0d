"""Input checks shared by the core: every bad input gets an error that names it.

A controller that silently accepts a NaN position hands a NaN velocity to a
robot; these helpers turn such inputs into ValueErrors at the boundary.
"""

from __future__ import annotations

import math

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
