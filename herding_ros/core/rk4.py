"""The one Runge-Kutta step every loop and model uses, numeric or symbolic.

The sheep move continuously while the dogs hold a velocity over a step (zero-order
hold), so a step advances both: x by the sheep's velocity field f(x, d), d at the
constant velocity u.  The same arithmetic serves numpy arrays (simulation) and CasADi
expressions (compiled integrators, the planner's and the oracle's models), so every
prediction of the package integrates the flock exactly as the simulator does.
"""

from __future__ import annotations

from typing import Callable, TypeVar

T = TypeVar('T')


def rk4_step(f: Callable[[T, T], T], x: T, d: T, u, h) -> T:
    """x after one classical RK4 step of length h under x' = f(x, d), d' = u."""
    k1 = f(x, d)
    k2 = f(x + 0.5 * h * k1, d + 0.5 * h * u)
    k3 = f(x + 0.5 * h * k2, d + 0.5 * h * u)
    k4 = f(x + h * k3, d + h * u)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
