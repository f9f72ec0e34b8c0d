"""The paper's controller: ``dog_control`` / ``dog_control_with_col`` as printed."""

from __future__ import annotations

import numpy as np

from herding_ros.control.recovery import Recovery
from herding_ros.core.barriers import Pen, ProtectedZone
from herding_ros.core.controller import HerdingController
from herding_ros.core.result import ControlResult


def paper_geometry(zones, pens, settings=None):
    """The ProtectedZone and Pen objects of (x, y, r) discs, exactly as given."""
    return [ProtectedZone((x, y), r) for x, y, r in zones], [Pen((x, y), r) for x, y, r in pens]


def paper_controller(
    model, n_sheep: int, n_dogs: int, zones, pens, dog_max_speed=None, settings=None, **options
) -> HerdingController:
    """The paper's HerdingController: min |u|^2 over the printed rows, no limits.

    ``dog_max_speed`` is accepted for a uniform signature and not put in the QP:
    the paper's dogs are unbounded single integrators (a simulator may still cap them).
    """
    zone_objects, pen_objects = paper_geometry(zones, pens)
    return HerdingController.of(
        model, n_sheep, n_dogs, zones=zone_objects, pens=pen_objects, **options
    )


class PaperPolicy:
    """min |u|^2 subject to the paper's rows; the QP's result is the tick's result.

    While a sheep is on the wrong side of a disc the QP is min |u - u_rec|^2 with
    ``Recovery``'s nominal, the only state in which this differs from the paper's.
    """

    modifiers: tuple = ()  # no row modifiers of its own

    def __init__(
        self,
        controller: HerdingController,
        dog_max_speed: float | None = None,
        recovery: Recovery = Recovery(),
    ) -> None:
        self.controller = controller
        self.dog_max_speed = dog_max_speed
        self.recovery = recovery

    def nominal(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> np.ndarray | None:
        """The QP's nominal: the recovery's while a sheep is on the wrong side, else none."""
        return self.recovery.nominal(self.controller, sheep_xy, dog_xy, self.dog_max_speed)

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        return self.controller.solve(sheep_xy, dog_xy, self.nominal(sheep_xy, dog_xy))
