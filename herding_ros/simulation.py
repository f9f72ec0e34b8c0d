"""The sampled-data arena loop shared by herding_sim, the tests and the Monte Carlo study.

Robots run a controller at ``control_rate`` with zero-order hold; the sheep move
continuously.  So each tick: the policy computes dog velocities from the sampled
state, then dogs and sheep are integrated together over the tick with
``substeps`` RK4 steps (dogs at constant velocity).  Dog velocities are capped at
``dog_max_speed`` (actuator saturation) whatever the policy asks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from herding_ros.model import CoincidentAgentsError, SheepModel
from herding_ros.policies import cap_speed
from herding_ros.scenario import Scenario


@dataclass
class Trajectory:
    """Sampled states (one per tick, plus the initial one) and the run's outcome."""

    times: np.ndarray
    sheep: np.ndarray            # (T, n, 2)
    dogs: np.ndarray             # (T, m, 2)
    dog_velocity: np.ndarray     # (T-1, m, 2), as applied
    status: list = field(default_factory=list)
    error: str | None = None
    metrics: dict = field(default_factory=dict)


def sheep_step(model: SheepModel, xs: np.ndarray, xd: np.ndarray, u: np.ndarray,
               dt: float) -> np.ndarray:
    """One RK4 step of the sheep with dogs moving at constant velocity u."""
    k1 = model._velocity(xs, xd)
    k2 = model._velocity(xs + 0.5 * dt * k1, xd + 0.5 * dt * u)
    k3 = model._velocity(xs + 0.5 * dt * k2, xd + 0.5 * dt * u)
    k4 = model._velocity(xs + dt * k3, xd + dt * u)
    return xs + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate(scenario: Scenario, policy) -> Trajectory:
    """Run ``policy`` on ``scenario`` for its duration and measure the outcome."""
    model = scenario.model
    dt = 1.0 / scenario.control_rate
    ticks = int(round(scenario.duration * scenario.control_rate))
    h = dt / scenario.substeps
    xs, xd = np.array(scenario.sheep, dtype=float), np.array(scenario.dogs, dtype=float)
    n, m = len(xs), len(xd)
    sheep = np.empty((ticks + 1, n, 2))
    dogs = np.empty((ticks + 1, m, 2))
    vel = np.zeros((ticks, m, 2))
    sheep[0], dogs[0] = xs, xd
    traj = Trajectory(np.arange(ticks + 1) * dt, sheep, dogs, vel)
    fails, slack = 0, 0.0
    done = ticks
    for k in range(ticks):
        try:
            out = policy(xs, xd)
            u = cap_speed(np.asarray(out.u, dtype=float).reshape(m, 2), scenario.dog_max_speed)
            for _ in range(scenario.substeps):
                xs = sheep_step(model, xs, xd, u, h)
                xd = xd + h * u
        except CoincidentAgentsError as exc:
            traj.error = f'tick {k}: {exc}'
            done = k
            break
        if not np.isfinite(xs).all():
            traj.error = f'tick {k}: sheep state became non-finite'
            done = k
            break
        fails += not out.ok
        slack = max(slack, out.max_slack)
        traj.status.append(out.status)
        vel[k] = u
        sheep[k + 1], dogs[k + 1] = xs, xd
    if done < ticks:
        traj.times, traj.sheep, traj.dogs = traj.times[:done + 1], sheep[:done + 1], dogs[:done + 1]
        traj.dog_velocity = vel[:done]
    traj.metrics = outcome_metrics(scenario, traj, fails, slack)
    return traj


def outcome_metrics(scenario: Scenario, traj: Trajectory, qp_failures: int,
                    max_slack: float) -> dict:
    """Success, breach time, closest approaches, collisions, effort: one run's numbers."""
    xs, xd, t = traj.sheep, traj.dogs, traj.times
    margins = []                                   # > 0 means the sheep is where it should be
    for x, y, r in scenario.zones:
        margins.append(np.linalg.norm(xs - (x, y), axis=-1) - r)
    for x, y, r in scenario.pens:
        margins.append(r - np.linalg.norm(xs - (x, y), axis=-1))
    if margins:
        worst = np.min(np.stack(margins), axis=0).min(axis=1)    # per sample
        breached = worst < 0
        breach_time = float(t[np.argmax(breached)]) if breached.any() else None
        closest = [float(mg.min()) for mg in margins]
    else:
        breached, breach_time, closest = np.zeros(len(t), bool), None, []
    d_sd = np.linalg.norm(xs[:, :, None, :] - xd[:, None, :, :], axis=-1)
    radius = scenario.collision_radius or scenario.r_s
    speeds = np.linalg.norm(traj.dog_velocity, axis=-1)
    return {
        'success': bool(not breached.any() and traj.error is None),
        'breach_time': breach_time,
        'closest_zone_margin': min(closest) if closest else None,
        'closest_per_zone': closest,
        'closest_dog_sheep': float(d_sd.min()),
        'collided': bool(d_sd.min() < radius),
        'qp_failures': int(qp_failures),
        'max_slack': float(max_slack),
        'max_dog_speed': float(speeds.max(initial=0.0)),
        'dog_distance': float((speeds.sum(axis=0) / scenario.control_rate).mean())
        if speeds.size else 0.0,
        'error': traj.error,
    }
