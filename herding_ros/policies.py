"""Dog policies the arena loop can run: the paper's CBF-QP, a parked baseline, and more.

A policy maps the current state to dog velocities once per control tick:
``policy(sheep_xy, dog_xy) -> PolicyOutput``.  Keeping this interface small lets
the simulation, the Monte Carlo study and the ROS node share one loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herding_ros.barriers import Pen, ProtectedZone
from herding_ros.controller import HerdingController
from herding_ros.design import choose_p1_p2
from herding_ros.scenario import Scenario


@dataclass
class PolicyOutput:
    """Dog velocities for one tick and what the controller reported."""

    u: np.ndarray
    ok: bool = True
    status: str = 'solved'
    min_barrier: float = np.inf
    max_slack: float = 0.0
    solve_time: float = 0.0


def cap_speed(u: np.ndarray, max_speed: float | None) -> np.ndarray:
    """Scale each dog's (vx, vy) down to ``max_speed`` keeping its direction."""
    if max_speed is None:
        return u
    speed = np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))


def controller_for(kind: str, model, n_sheep: int, n_dogs: int, zones, pens,
                   max_speed: float | None, settings=None, **options) -> HerdingController:
    """The HerdingController of controller ``kind`` ('paper' or 'practical').

    ``zones`` and ``pens`` are (x, y, r) triples; ``options`` go to HerdingController
    (p1, p2, gamma, collision, collision_radius, dog_separation, compile);
    ``settings`` is the practical controller's PracticalSettings (None: defaults).
    One place for the scenario loop and the ROS node.
    """
    if kind == 'practical':
        from herding_ros.practical import PracticalSettings, practical_controller  # noqa: PLC0415
        if max_speed is None:
            raise ValueError('the practical controller needs a dog speed limit')
        return practical_controller(model, n_sheep, n_dogs, zones, pens, max_speed,
                                    settings=settings or PracticalSettings(), **options)
    zone_objects, pen_objects = barrier_geometry(kind, zones, pens)
    return HerdingController(model, n_sheep, n_dogs, zones=zone_objects, pens=pen_objects,
                             **options)


def barrier_geometry(kind: str, zones, pens, settings=None):
    """The ProtectedZone and Pen objects controller ``kind`` puts in its rows."""
    if kind == 'practical':
        from herding_ros.practical import PracticalSettings, practical_geometry  # noqa: PLC0415
        return practical_geometry(zones, pens, settings or PracticalSettings())
    return [ProtectedZone((x, y), r) for x, y, r in zones], [Pen((x, y), r) for x, y, r in pens]


def policy_for(kind: str, controller: HerdingController, zones, pens,
               max_speed: float | None, rate: float, settings=None):
    """The policy that runs ``controller`` for controller ``kind`` ('paper' or 'practical')."""
    if kind == 'practical':
        from herding_ros.practical import PracticalPolicy, PracticalSettings  # noqa: PLC0415
        return PracticalPolicy(controller, zones, pens, max_speed, rate,
                               settings or PracticalSettings())
    return PaperPolicy(controller)


def _practical_settings(scenario: Scenario):
    """The scenario's PracticalSettings when it runs the practical controller, else None."""
    return scenario.practical_settings if scenario.controller == 'practical' else None


def build_controller(scenario: Scenario, compile: str | bool = 'auto') -> HerdingController:
    """The HerdingController a scenario describes (problem size from its initial state)."""
    return controller_for(
        scenario.controller, scenario.model, len(scenario.sheep), len(scenario.dogs),
        scenario.zones, scenario.pens, scenario.dog_max_speed,
        settings=_practical_settings(scenario),
        p1=3.0 if scenario.p1 == 'auto' else scenario.p1,
        p2=3.0 if scenario.p2 == 'auto' else scenario.p2, gamma=scenario.gamma,
        collision=scenario.collision, collision_radius=scenario.collision_radius,
        dog_separation=scenario.dog_separation, compile=compile)


def configure_gains(controller: HerdingController, scenario: Scenario) -> None:
    """Apply the scenario's model, zones and p1, p2 ('auto': chosen by the conditions).

    A controller is reused for every run of a size, so everything a run may change
    (goal, gains, zone and pen positions) is set here, before p1 and p2 are chosen.
    """
    controller.set_model(scenario.model)
    controller.set_zones(*barrier_geometry(scenario.controller, scenario.zones, scenario.pens,
                                           _practical_settings(scenario)))
    p1, p2 = scenario.p1, scenario.p2
    if 'auto' in (p1, p2):
        a1, a2 = choose_p1_p2(controller, scenario.sheep, scenario.dogs)
        p1 = a1 if p1 == 'auto' else p1
        p2 = a2 if p2 == 'auto' else p2
    controller.set_gains(p1=p1, p2=p2, gamma=scenario.gamma)
    controller.reset()


class PaperPolicy:
    """``dog_control`` / ``dog_control_with_col`` as printed: min |u|^2, no limits."""

    def __init__(self, controller: HerdingController) -> None:
        self.controller = controller

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> PolicyOutput:
        res = self.controller.solve(sheep_xy, dog_xy)
        return PolicyOutput(res.u, res.ok, res.status, res.min_barrier, res.max_slack,
                            res.solve_time)


class ParkedPolicy:
    """Naive baseline: every dog drives to the centre of the zone nearest the flock, stays."""

    def __init__(self, scenario: Scenario) -> None:
        self.centres = np.array([z[:2] for z in scenario.zones] or [scenario.goal], dtype=float)
        self.max_speed = scenario.dog_max_speed
        self.rate = scenario.control_rate

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> PolicyOutput:
        flock = sheep_xy.mean(axis=0)
        target = self.centres[np.argmin(np.linalg.norm(self.centres - flock, axis=1))]
        # Arrive within one tick at most, never overshoot the centre.
        u = (target - dog_xy) * self.rate
        return PolicyOutput(cap_speed(u, self.max_speed))


def make_policy(scenario: Scenario, controller: HerdingController | None = None):
    """The policy object for ``scenario.controller``."""
    if scenario.controller == 'parked':
        return ParkedPolicy(scenario)
    if controller is None:
        controller = build_controller(scenario)
    configure_gains(controller, scenario)
    return policy_for(scenario.controller, controller, scenario.zones, scenario.pens,
                      scenario.dog_max_speed, scenario.control_rate,
                      _practical_settings(scenario))
