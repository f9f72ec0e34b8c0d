"""What one run produced: the sampled trajectory and the numbers that judge it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trajectory:
    """Sampled states (one per tick, plus the initial one) and the run's outcome."""

    times: np.ndarray
    sheep: np.ndarray  # (T, n, 2)
    dogs: np.ndarray  # (T, m, 2)
    dog_velocity: np.ndarray  # (T-1, m, 2), as applied
    status: list = field(default_factory=list)
    error: str | None = None
    metrics: dict = field(default_factory=dict)
    qp_failures: int = 0  # ticks whose controller gave no certified answer
    max_slack: float = 0.0  # largest herding-row slack of any tick
    contacts: dict | None = None  # contacts per pair class (robot bodies; sim/contact.py)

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


def outcome_metrics(scenario, traj: Trajectory, qp_failures: int, max_slack: float) -> dict:
    """Success, breach time, closest approaches, collisions, effort: one run's numbers."""
    xs, xd, t = traj.sheep, traj.dogs, traj.times
    margins = boundary_margins(scenario, xs)
    recovered_at, recovered = 0.0, True
    if margins:
        worst = np.min(np.stack(margins), axis=0).min(axis=1)  # per sample
        # Sheep that start on the wrong side must first be brought out (recovery); a
        # breach is a sample on the wrong side after that.  From a clean start: t = 0.
        out = np.flatnonzero(worst >= 0)
        first = int(out[0]) if out.size else len(t)
        recovered_at = float(t[first]) if out.size else None
        recovered = out.size > 0 and recovered_at <= scenario.recovery_limit
        breached = worst < 0
        breached[:first] = False
        breach_time = float(t[np.argmax(breached)]) if breached.any() else None
        closest = [float(mg[first:].min()) if first < len(t) else float(mg.min()) for mg in margins]
    else:
        breached, breach_time, closest = np.zeros(len(t), bool), None, []
    d_sd = np.linalg.norm(xs[:, :, None, :] - xd[:, None, :, :], axis=-1)
    bodies = body_metrics(scenario, xs, xd, traj.contacts)
    if scenario.drives_robots:
        # Robot bodies touch when the physics had to push them (sim/contact.py): any such
        # contact of a dog (with a dog, a sheep robot or a wall) is a collision.  Where a
        # dog or a sheep is a point (no body), a dog within R_S of a sheep has collided,
        # as the paper defines it.
        collided = (
            bodies['contacts_dog_dog'] + bodies['contacts_dog_sheep'] + bodies['contacts_dog_wall']
            > 0
        )
        if not (scenario.dog_mode == 'robot' and scenario.sheep_mode == 'robot'):
            collided = collided or bool(d_sd.min() < scenario.r_s)
    else:  # point agents collide within the controller's collision radius (the paper)
        collided = bool(d_sd.min() < (scenario.collision_radius or scenario.r_s))
    speeds = np.linalg.norm(traj.dog_velocity, axis=-1)
    return {
        'success': bool(recovered and not breached.any() and traj.error is None),
        'breach_time': breach_time,
        'recovered_at': recovered_at,
        'closest_zone_margin': min(closest) if closest else None,
        'closest_per_zone': closest,
        'closest_dog_sheep': float(d_sd.min()),
        'collided': bool(collided),
        **bodies,
        'qp_failures': int(qp_failures),
        'max_slack': float(max_slack),
        'max_dog_speed': float(speeds.max(initial=0.0)),
        'dog_distance': float((speeds.sum(axis=0) / scenario.control_rate).mean())
        if speeds.size
        else 0.0,
        # The team's total effort, sum over dogs and ticks of |u| dt [m]: what the
        # centralized QP minimises tick by tick ("budget efficiency").
        'dog_effort': float(speeds.sum() / scenario.control_rate),
        'error': traj.error,
    }


#: Contact counters per pair class, as results.csv names them.
CONTACT_KEYS = (
    'contacts_dog_dog',
    'contacts_dog_sheep',
    'contacts_sheep_sheep',
    'contacts_dog_wall',
    'contacts_sheep_wall',
)


def _closest_pair(points: np.ndarray) -> float | None:
    """Smallest distance between two of the (T, k, 2) points over time (None if k < 2)."""
    k = points.shape[1]
    if k < 2:
        return None
    d = np.linalg.norm(points[:, :, None, :] - points[:, None, :, :], axis=-1)
    iu = np.triu_indices(k, 1)
    return float(d[:, iu[0], iu[1]].min())


def body_metrics(scenario, xs: np.ndarray, xd: np.ndarray, contacts: dict | None) -> dict:
    """Closest distances (between centres; to a wall: a centre's distance to the
    nearest edge) and contact counts per pair class of one run."""
    bounds = getattr(scenario, 'arena', None)
    wall = None
    if bounds is not None:
        xmin, xmax, ymin, ymax = bounds
        pts = np.concatenate([xs.reshape(-1, 2), xd.reshape(-1, 2)])
        wall = float(
            np.min([pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]])
        )
    out = {
        'closest_dog_dog': _closest_pair(xd),
        'closest_sheep_sheep': _closest_pair(xs),
        'closest_wall': wall,
    }
    out.update({k: int((contacts or {}).get(k, 0)) for k in CONTACT_KEYS})
    return out


def finish(scenario, traj: Trajectory, done: int) -> Trajectory:
    """Cut the arrays after the last completed tick ``done`` and measure the run.

    Both loops (the ideal one and the arena's) end this way, so a run stopped by
    coincident agents reports the same way whichever loop ran it.
    """
    if done < len(traj.dog_velocity):
        traj.times, traj.sheep, traj.dogs = (
            traj.times[: done + 1],
            traj.sheep[: done + 1],
            traj.dogs[: done + 1],
        )
        traj.dog_velocity = traj.dog_velocity[:done]
    traj.metrics = outcome_metrics(scenario, traj, traj.qp_failures, traj.max_slack)
    return traj
