"""The predictive controller: a receding-horizon plan as the CBF-QP's nominal velocity.

Every tick the planner (core/planner.py) improves the dogs' velocity plan over the
next ``blocks x block_time`` seconds with the sheep model rolled forward, starting
from the previous plan shifted by one tick and pulled towards the practical
controller's pre-positioning.  The plan's first velocity is then ``u_nom`` of the
practical controller's CBF-QP (same HerdingController, same rows: speed octagon,
soft herding rows, hard collision rows, walls), so whenever the paper's rows are
feasible the command satisfies them: the barrier keeps the last word.

The plan also sets the collision rows' gain for the tick: it was made with the rows
at ``collision_gain``, so the filter admits the approach its first velocity makes
(the least gain in [gamma, collision_gain] that keeps it) and no faster one.  At the
practical default gamma = 5 a dog must give way to a charging sheep from 0.6 m out;
the plan has checked the closer stand over its horizon (docs/predictive.md).

When the herding rows cannot all hold, the QP's soft rows decide as they do for the
practical controller: letting the plan lead then instead (filtered by the hard rows
only) was measured and lost runs the practical controller wins (docs/results/predictive.md).

A tick whose planning fails or runs out of its ``budget`` uses the previous plan's
next step (never nothing) and says so in ``ControlResult.plan_status``.  The budget
is counted on ``planner.clock``: the live node sets its wall clock there; every
simulated loop leaves it unset, so a study's rows do not depend on the machine.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from herding_ros.control.practical import PracticalPolicy, PracticalSettings, practical_controller
from herding_ros.core.controller import HerdingController
from herding_ros.core.limits import cap_speed
from herding_ros.core.planner import PredictiveSettings, RecedingHorizonPlanner, compiled_steps
from herding_ros.core.result import ControlResult
from herding_ros.core.row_modifiers import OCTAGON_APOTHEM, CollisionGainWindow, VelocityErrorMargin


def predictive_controller(
    model,
    n_sheep: int,
    n_dogs: int,
    zones,
    pens,
    dog_max_speed: float | None,
    settings=None,
    **kwargs,
) -> HerdingController:
    """The practical HerdingController, with the planner's compiled functions built now:
    a node makes its policy at the first full set of poses, and that tick must not wait
    for code generation."""
    controller = practical_controller(
        model, n_sheep, n_dogs, zones, pens, dog_max_speed, settings, **kwargs
    )
    compiled_steps(n_sheep, n_dogs, kwargs.get('compile', 'auto'))
    return controller


def collision_radius(controller: HerdingController) -> float:
    """The dog-sheep distance the controller's collision rows keep (R_S without them)."""
    barrier = controller.collision_barrier
    return controller.model.r_s if barrier is None else barrier.radius


class PredictivePolicy:
    """Plan, then filter the plan's first step through the practical CBF-QP."""

    def __init__(
        self,
        controller: HerdingController,
        zones,
        pens,
        dog_max_speed: float,
        control_rate: float,
        settings: PredictiveSettings | None = None,
        practical: PracticalSettings | None = None,
        sheep_max_speed: float | None = None,
    ) -> None:
        self.controller = controller
        self.practical = PracticalPolicy(controller, zones, pens, dog_max_speed, practical)
        self.dt = 1.0 / float(control_rate)
        self.dog_max_speed = float(dog_max_speed)
        # Planned speeds the CBF-QP's speed octagon admits in every direction.
        self.planner = planner = RecedingHorizonPlanner(
            controller.n_sheep,
            controller.n_dogs,
            OCTAGON_APOTHEM * dog_max_speed,
            settings,
            collision_radius(controller),
        )
        planner.set_geometry(list(zones), list(pens))
        planner.sheep_max_speed = None if sheep_max_speed is None else float(sheep_max_speed)
        self.last_plan = None
        # The filter admits the approach the plan checked, no faster one.
        self.window = CollisionGainWindow()
        self.modifiers = (*self.practical.modifiers, self.window)

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        start = time.perf_counter()
        sheep, dogs = np.asarray(sheep_xy, dtype=float), np.asarray(dog_xy, dtype=float)
        self.planner.set_model(self.controller.model)  # the adaptive estimate, if any
        # An adaptive estimate's velocity error widens the plan's clearance by the distance
        # the filter's rows give up at the pair they cost most (at most doubling it).
        radius = collision_radius(self.controller)
        error = self.controller.find(VelocityErrorMargin)
        extra = 0.0 if error is None else error.extra(self.controller, sheep, dogs).max(initial=0.0)
        self.planner.collision_radius = radius + min(extra / self.controller.gamma, radius)
        u_ref = self.practical.nominal(sheep, dogs)
        plan = self.planner.plan(sheep, dogs, u_ref, self.dt)
        self.last_plan = plan
        u_nom = cap_speed(plan.u[0], OCTAGON_APOTHEM * self.dog_max_speed)
        top = self.filter_gain_limit()
        self.window.window = (min(self.controller.gamma, top), top)
        out = self.controller.solve(sheep, dogs, u_nominal=u_nom)
        return replace(out, solve_time=time.perf_counter() - start, plan_status=plan.status)

    def filter_gain_limit(self) -> float:
        """The highest collision gain the filter may use: ``collision_gain``, and at most
        half the control rate.  A sampled row d/dt h >= -g h lets h shrink by g x dt in
        one tick; at g dt = 1 (gain 20 at 20 Hz) a dog could close the whole clearance
        between two ticks, so the filter keeps g dt <= 1/2 (25 at 50 Hz: no limit at
        the default 20)."""
        return min(self.planner.settings.collision_gain, 0.5 / self.dt)
