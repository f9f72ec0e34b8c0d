"""The sampled-data arena loop shared by herding_sim, the tests and the Monte Carlo study.

Robots run a controller at ``control_rate`` with zero-order hold; the sheep move
continuously.  So each tick: the policy computes dog velocities from the sampled
state, then dogs and sheep are integrated together over the tick with
``substeps`` RK4 steps (dogs at constant velocity).  Dog velocities are capped at
``dog_max_speed`` (actuator saturation) whatever the policy asks.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.limits import cap_speed
from herding_ros.core.model import CoincidentAgentsError, SheepModel
from herding_ros.core.rk4 import rk4_step
from herding_ros.sim.arena import simulate_arena
from herding_ros.sim.outcome import Trajectory, boundary_margins, finish, outcome_metrics
from herding_ros.sim.scenario import Scenario

__all__ = [
    'SheepIntegrator',
    'Trajectory',
    'boundary_margins',
    'outcome_metrics',
    'sheep_rk4',
    'sheep_step',
    'simulate',
]


def sheep_step(
    model: SheepModel,
    xs: np.ndarray,
    xd: np.ndarray,
    u: np.ndarray,
    dt: float,
    max_speed: float | None = None,
) -> np.ndarray:
    """One RK4 step of the sheep with dogs moving at constant velocity u (each sheep's
    speed saturated at ``max_speed``; None: the paper's unbounded sheep)."""

    def f(x, d):
        return cap_speed(model._velocity(x, d), max_speed)

    return rk4_step(f, xs, xd, u, dt)


def sheep_rk4(model: SheepModel, n_sheep: int, n_dogs: int) -> ca.Function:
    """``sheep_step`` as a CasADi function (xs, xd, u, gains, h) -> xs, flat (x, y) pairs.

    ``gains`` = (k_s, k_g, k_d, r_s, goal_x, goal_y) are an input, so one function
    serves every model of a size; the simulator compiles it, the oracle inlines it.
    """
    xs, xd = ca.SX.sym('xs', 2 * n_sheep), ca.SX.sym('xd', 2 * n_dogs)
    u, p, h = ca.SX.sym('u', 2 * n_dogs), ca.SX.sym('p', 6), ca.SX.sym('dt')
    gains = [p[i] for i in range(6)]

    def f(x, d):
        fx = model.symbolic_velocity(ca.reshape(x, 2, n_sheep).T, ca.reshape(d, 2, n_dogs).T, gains)
        return ca.vec(fx.T)

    return ca.Function('sheep_rk4', [xs, xd, u, p, h], [rk4_step(f, xs, xd, u, h)])


class SheepIntegrator:
    """``sheep_step`` compiled for one flock size: ~30x faster than numpy for small flocks.

    The simulator spends most of its time here (substeps x 4 model evaluations per
    tick), so the RK4 step is generated as C like the barrier rows.  It reproduces
    ``sheep_step`` to round-off (tested); gains are parameters, so one integrator
    serves every run of a Monte Carlo cell.
    """

    def __init__(
        self, model: SheepModel, n_sheep: int, n_dogs: int, compile: str | bool = 'auto'
    ) -> None:
        self.function, self.compiled = maybe_compile(sheep_rk4(model, n_sheep, n_dogs), compile)
        self._buf = BufferedFunction(self.function)
        self.n_sheep, self.n_dogs = n_sheep, n_dogs
        self.set_model(model)

    def set_model(self, model: SheepModel) -> None:
        """Use other gains or goal (same sizes) without rebuilding."""
        self.model = model
        self._buf.inputs[3][:] = model.gain_vector()

    def advance(
        self, xs: np.ndarray, xd: np.ndarray, u: np.ndarray, dt: float, substeps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sheep and dogs after ``substeps`` RK4 steps of dt / substeps (dogs at velocity u)."""
        buf, h = self._buf, dt / substeps
        x_in, d_in = buf.inputs[0], buf.inputs[1]
        x_in[:] = xs.ravel()
        d_in[:] = xd.ravel()
        buf.inputs[2][:] = u.ravel()
        buf.inputs[4][0] = h
        step = h * u.ravel()
        for _ in range(substeps):
            out = buf()[0]
            x_in[:] = out
            d_in += step
        if not np.isfinite(x_in).all():
            self.model.velocity(xs, xd)  # raises CoincidentAgentsError if that is why
            raise CoincidentAgentsError('sheep state became non-finite (agents nearly coincide)')
        return x_in.reshape(-1, 2).copy(), d_in.reshape(-1, 2).copy()


def simulate(scenario: Scenario, policy, integrator: SheepIntegrator | None = None) -> Trajectory:
    """Run ``policy`` on ``scenario`` for its duration and measure the outcome.

    The paper's ideal agents (``scenario.ideal``) run the compiled single-integrator
    loop below; robots, sensing effects, capped sheep or walls run ``arena.py``.
    """
    if not scenario.ideal:
        return simulate_arena(scenario, policy)
    model = scenario.model
    dt = 1.0 / scenario.control_rate
    ticks = scenario.ticks
    xs, xd = np.array(scenario.sheep, dtype=float), np.array(scenario.dogs, dtype=float)
    n, m = len(xs), len(xd)
    if integrator is None:
        integrator = SheepIntegrator(model, n, m)
    integrator.set_model(model)
    sheep = np.empty((ticks + 1, n, 2))
    dogs = np.empty((ticks + 1, m, 2))
    vel = np.zeros((ticks, m, 2))
    sheep[0], dogs[0] = xs, xd
    traj = Trajectory(np.arange(ticks + 1) * dt, sheep, dogs, vel)
    done = ticks
    for k in range(ticks):
        try:
            out = policy(xs, xd)
            u = cap_speed(np.asarray(out.u, dtype=float).reshape(m, 2), scenario.dog_max_speed)
            xs, xd = integrator.advance(xs, xd, u, dt, scenario.substeps)
        except CoincidentAgentsError as exc:
            traj.error = f'tick {k}: {exc}'
            done = k
            break
        traj.record(out)
        vel[k] = u
        sheep[k + 1], dogs[k + 1] = xs, xd
    return finish(scenario, traj, done)
