"""Naive baseline: every dog drives to the centre of the zone nearest the flock and stays.

No QP: it is the yardstick a controller must beat to be worth its barrier rows.
"""

from __future__ import annotations

import numpy as np

from herding_ros.core.controller import ControlResult
from herding_ros.core.limits import cap_speed


class ParkedPolicy:
    """Dogs to the centre of the zone nearest the flock's centre (the goal without zones)."""

    def __init__(self, zones, goal, dog_max_speed: float | None, control_rate: float) -> None:
        self.centres = np.array([z[:2] for z in zones] or [goal], dtype=float)
        self.dog_max_speed = dog_max_speed
        self.rate = float(control_rate)

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        flock = sheep_xy.mean(axis=0)
        target = self.centres[np.argmin(np.linalg.norm(self.centres - flock, axis=1))]
        # Arrive within one tick at most, never overshoot the centre.
        u = (target - dog_xy) * self.rate
        return ControlResult(cap_speed(u, self.dog_max_speed), status='parked')
