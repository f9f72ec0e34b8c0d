"""The dogs' head start: can any dog reach the flock's way into a zone before the flock?

A defence with speed-capped dogs can only be as good as the dogs' geometry allows.
Let the flock move as it would without dogs (the same sheep model, k_D = 0) and
find the first time t_F and place p at which a sheep crosses into a keep-out zone
(or out of a pen).  The nearest dog needs at least t_D = |x_D - p| / v_max to get
there.  The head start is t_F - t_D:

* >= 0: some dog can stand at the entry point before the first sheep arrives;
* < 0: none can.  Dogs still repel from a distance and may deflect the flock, so
  such runs are not lost by definition, but no controller can block the entry.

It is a property of the initial state, not of a controller: the Monte Carlo study
records it per run (``head_start`` in results.csv) and splits every controller's
success by it, which separates runs lost to control from runs lost to geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from herding_ros.sim.arena import sheep_rk4_capped
from herding_ros.sim.scenario import Scenario
from herding_ros.sim.simulation import SheepIntegrator, boundary_margins


@dataclass(frozen=True)
class FlockArrival:
    """Where and when the undisturbed flock first breaches a zone or pen (None: never)."""

    time: float | None
    point: np.ndarray | None


def flock_arrival(scenario: Scenario, integrator=None) -> FlockArrival:
    """Integrate the sheep without dogs (k_D = 0) until one breaches, or for the duration.

    Uses the scenario's control period and sub-steps, so the time is that of the
    first sampled tick at which the breach is seen, as in ``outcome_metrics``.
    ``integrator``: a SheepIntegrator of this size to reuse (its model is replaced).
    """
    model = replace(scenario.model, k_d=0.0)
    xs = np.array(scenario.sheep, dtype=float)
    xd = np.array(scenario.dogs, dtype=float)
    n, m = len(xs), len(xd)
    if scenario.sheep_max_speed is not None:  # capped sheep: the arena's model
        return _capped_arrival(scenario, model, xs, xd)
    if integrator is None:
        integrator = SheepIntegrator(model, n, m)
    integrator.set_model(model)
    dt = 1.0 / scenario.control_rate
    still = np.zeros((m, 2))
    for k in range(scenario.ticks + 1):
        point = _breach(scenario, xs)
        if point is not None:
            return FlockArrival(k * dt, point)
        xs, _ = integrator.advance(xs, xd, still, dt, scenario.substeps)
    return FlockArrival(None, None)


def _capped_arrival(scenario: Scenario, model, xs: np.ndarray, xd: np.ndarray) -> FlockArrival:
    """flock_arrival for sheep that saturate at ``sheep_max_speed`` (numpy RK4)."""
    dt = 1.0 / scenario.control_rate
    h = dt / scenario.substeps
    for k in range(scenario.ticks + 1):
        point = _breach(scenario, xs)
        if point is not None:
            return FlockArrival(k * dt, point)
        for _ in range(scenario.substeps):
            xs = sheep_rk4_capped(model, xs, xd, h, scenario.sheep_max_speed)
    return FlockArrival(None, None)


def _breach(scenario: Scenario, xs: np.ndarray) -> np.ndarray | None:
    """The position of the deepest breaching sheep, or None."""
    margins = boundary_margins(scenario, xs)
    if not margins:
        return None
    worst = np.min(np.stack(margins), axis=0)
    i = int(worst.argmin())
    return xs[i].copy() if worst[i] < 0 else None


def head_start(scenario: Scenario, integrator=None) -> float:
    """t_F - t_D in seconds (see module docstring); inf when the flock breaches nothing.

    Without a speed cap (``dog_max_speed`` None) dogs arrive at once: t_D = 0.
    """
    arrival = flock_arrival(scenario, integrator)
    if arrival.time is None:
        return math.inf
    if scenario.dog_max_speed is None:
        return arrival.time
    dogs = np.asarray(scenario.dogs, dtype=float)
    nearest = float(np.linalg.norm(dogs - arrival.point, axis=1).min())
    return arrival.time - nearest / scenario.dog_max_speed
