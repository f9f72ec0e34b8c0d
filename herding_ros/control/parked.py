"""Naive baseline: every dog drives to the centre of the zone nearest the flock and stays.

No QP: it is the yardstick a controller must beat to be worth its barrier rows.
"""

from __future__ import annotations

import numpy as np

from herding_ros.core.limits import cap_speed
from herding_ros.core.result import ControlResult


class ParkedPolicy:
    """Dogs to the centre of the zone nearest the flock's centre (the goal without zones).

    With a ``separation`` (robot dogs) the dogs park on a ring around that centre,
    adjacent places ``separation`` apart, each dog taking the place in its own
    direction from the centre (their angular order kept, so their paths do not
    cross): robots cannot all stand on one point.
    """

    modifiers: tuple = ()  # no QP

    def __init__(
        self,
        zones,
        goal,
        dog_max_speed: float | None,
        control_rate: float,
        separation: float | None = None,
    ) -> None:
        self.centres = np.array([z[:2] for z in zones] or [goal], dtype=float)
        self.dog_max_speed = dog_max_speed
        self.rate = float(control_rate)
        self.separation = separation

    def places(self, centre: np.ndarray, dog_xy: np.ndarray) -> np.ndarray:
        """Where each dog parks: the centre, or its place on the ring."""
        m = len(dog_xy)
        if not self.separation or m < 2:
            return np.repeat(centre[None], m, axis=0)
        ring = self.separation / (2.0 * np.sin(np.pi / m))
        rel = dog_xy - centre
        angle = np.arctan2(rel[:, 1], rel[:, 0])
        # The slots face the dogs (centred on their mean direction), and the dogs take them
        # in their angular order counted from the side away from them: no paths cross.
        mean = np.arctan2(np.sin(angle).sum(), np.cos(angle).sum())
        start = mean - np.pi
        order = np.argsort(np.mod(angle - start, 2.0 * np.pi), kind='stable')
        slots = start + np.pi / m + 2.0 * np.pi * np.arange(m) / m
        out = np.empty_like(dog_xy)
        out[order] = centre + ring * np.c_[np.cos(slots), np.sin(slots)]
        return out

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        flock = sheep_xy.mean(axis=0)
        target = self.centres[np.argmin(np.linalg.norm(self.centres - flock, axis=1))]
        # Arrive within one tick at most, never overshoot the place.
        u = (self.places(target, dog_xy) - dog_xy) * self.rate
        return ControlResult(cap_speed(u, self.dog_max_speed), status='parked')
