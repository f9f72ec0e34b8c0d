"""What one run produced: the sampled trajectory and the numbers that judge it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
    qp_failures: int = 0         # ticks whose controller gave no certified answer
    max_slack: float = 0.0       # largest herding-row slack of any tick

    def record(self, out) -> None:
        """Book one tick's ControlResult (the same in every loop that runs a policy)."""
        self.qp_failures += not out.ok
        self.max_slack = max(self.max_slack, out.max_slack)
        self.status.append(out.status)


def boundary_margins(scenario, xs: np.ndarray) -> list[np.ndarray]:
    """Each sheep's distance to each zone's and pen's boundary, > 0 on the right side.

    One array per zone, then per pen, shaped like ``xs`` without its last axis.
    """
    margins = [np.linalg.norm(xs - (x, y), axis=-1) - r for x, y, r in scenario.zones]
    return margins + [r - np.linalg.norm(xs - (x, y), axis=-1) for x, y, r in scenario.pens]


def outcome_metrics(scenario, traj: Trajectory, qp_failures: int,
                    max_slack: float) -> dict:
    """Success, breach time, closest approaches, collisions, effort: one run's numbers."""
    xs, xd, t = traj.sheep, traj.dogs, traj.times
    margins = boundary_margins(scenario, xs)
    if margins:
        worst = np.min(np.stack(margins), axis=0).min(axis=1)    # per sample
        breached = worst < 0
        breach_time = float(t[np.argmax(breached)]) if breached.any() else None
        closest = [float(mg.min()) for mg in margins]
    else:
        breached, breach_time, closest = np.zeros(len(t), bool), None, []
    d_sd = np.linalg.norm(xs[:, :, None, :] - xd[:, None, :, :], axis=-1)
    # Robots collide when their bodies' centres come within R_S (two Khepera bodies touch at
    # 0.14 m), whatever radius the controller keeps between offset points; point agents
    # collide within the controller's collision radius, as the paper defines it.
    radius = (scenario.r_s if scenario.drives_robots
              else scenario.collision_radius or scenario.r_s)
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


def finish(scenario, traj: Trajectory, done: int) -> Trajectory:
    """Cut the arrays after the last completed tick ``done`` and measure the run.

    Both loops (the ideal one and the arena's) end this way, so a run stopped by
    coincident agents reports the same way whichever loop ran it.
    """
    if done < len(traj.dog_velocity):
        traj.times, traj.sheep, traj.dogs = (traj.times[:done + 1], traj.sheep[:done + 1],
                                             traj.dogs[:done + 1])
        traj.dog_velocity = traj.dog_velocity[:done]
    traj.metrics = outcome_metrics(scenario, traj, traj.qp_failures, traj.max_slack)
    return traj
