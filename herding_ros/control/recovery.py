"""Recovery: where dogs head while a sheep is on the wrong side of a disc.

A sheep already inside a keep-out zone (or outside a pen) at start, after a late
enable or after a breach has no row the paper's design can satisfy (h < 0); the
controller aims that row at ``RECOVERY_CLEARANCE`` beyond the edge (core/controller.py),
which a QP of min |u|^2 meets only by commanding a distant dog ever faster, and not
at all for a sheep at a zone's centre (where dh/dx = 0).  A dog pushes a sheep away
from itself, so the nominal velocity below sends one dog per intruding sheep to the
point ``standoff`` beyond the collision radius behind it, seen from its way out
(for a zone, towards the centre; for a pen, away from it), and keeps it there until
the sheep is out.  Kinds with a nominal of their own (practical, predictive, parked)
already stand their dogs inside the zone and keep it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herding_ros.core.design import wrong_side
from herding_ros.core.limits import cap_speed


@dataclass(frozen=True)
class Recovery:
    """Settings of the recovery nominal (frozen: one object per policy)."""

    standoff: float = 0.05  # the dog stands this far beyond the collision radius [m]
    gain: float = 2.0  # nominal velocity = gain x (target - dog) [1/s]

    def targets(
        self, sheep_xy: np.ndarray, dog_xy: np.ndarray, zones, pens, reach: float
    ) -> dict[int, np.ndarray]:
        """{dog index: target} for the dogs assigned to intruders, deepest sheep first,
        each taking the nearest free dog, ``reach`` behind its sheep; no intruder: empty."""
        discs = [(*disc.center, disc.radius) for disc in [*zones, *pens]]
        wanted = wrong_side(discs[: len(zones)], discs[len(zones) :], sheep_xy)
        free = list(range(len(dog_xy)))
        out: dict[int, np.ndarray] = {}
        for i, z, _ in sorted(wanted, key=lambda w: -w[2]):
            if not free:
                break
            c, sign = np.asarray(discs[z][:2]), 1.0 if z < len(zones) else -1.0
            p = sheep_xy[i]
            k = free[int(np.argmin([np.hypot(*(dog_xy[j] - p)) for j in free]))]
            free.remove(k)
            away = p - c if np.hypot(*(p - c)) > 1e-3 else p - dog_xy[k]
            e = sign * away / max(np.hypot(*away), 1e-9)  # the sheep's way out
            out[k] = p - reach * e
        return out

    def nominal(
        self, controller, sheep_xy: np.ndarray, dog_xy: np.ndarray, max_speed: float | None
    ) -> np.ndarray | None:
        """(m, 2) nominal velocities while a sheep is on the wrong side (dogs without an
        intruder: zero), None when every sheep is where it belongs."""
        xs, xd = np.asarray(sheep_xy, dtype=float), np.asarray(dog_xy, dtype=float)
        barrier = controller.collision_barrier
        reach = (barrier.radius if barrier is not None else 0.0) + self.standoff
        targets = self.targets(xs, xd, controller.zones, controller.pens, reach)
        if not targets:
            return None
        u = np.zeros_like(xd)
        for k, target in targets.items():
            u[k] = self.gain * (target - xd[k])
        return cap_speed(u, max_speed)
