"""A receding-horizon planner for the dogs: the oracle's program, one QP per control tick.

The CBF-QP looks one tick ahead; under speed limits that is too short to win a
race to the flock.  This planner optimises the dogs' velocities over a horizon of
``blocks`` piecewise-constant blocks (each ``samples_per_block`` RK4 steps of the
sheep model, the dogs at their block's velocity), for the program

    max  t - (rho / 2) |U - U_ref|^2
    s.t. margin of every sampled sheep to every zone (pen)  >= t,   t <= target
         h_{k+1} >= exp(-g dt) h_k, h = |sheep - dog| - (R + clearance), g = collision_gain
                                                   (soft, price ``collision_price``)
         |u_jb| <= dog_max_speed    (a box in the QP, the disc by projection)

with U_ref the practical controller's pre-positioning velocity, so a flock no
dog can reach in time leaves the dogs doing what the practical controller does.
It is solved by *real-time iteration*: every tick the previous plan, shifted by
one tick, is the linearisation point; the sheep rollout and its sensitivities to
every block's velocity come from one compiled RK4 step (value and Jacobians,
generated C) chained in numpy; the lowest margins and closest dog-sheep pairs
become the linearised rows of one small dense QP (ProxSuite) with a trust region.
``iterations`` repeats that step while the tick's ``budget`` lasts.  A tick whose
QP fails or whose budget is gone before it keeps the shifted previous plan.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.limits import cap_speed, cap_speed_symbolic, compiled_cap
from herding_ros.core.model import SheepModel
from herding_ros.core.portable import proxsuite
from herding_ros.core.rk4 import rk4_step
from herding_ros.core.validation import check_settings, setting, settings_from_dict

INF = 1e20
#: ProxSuite iterations per plan step (a bounded time per tick).
MAX_QP_ITERATIONS = 60
#: Bound on the margin level t and the collision slack [m]: far beyond any arena.
BIG = 100.0


@dataclass(frozen=True)
class PredictiveSettings:
    """Horizon, weights and budget of the receding-horizon planner (docs/predictive.md)."""

    blocks: int = setting(
        10, 'piecewise-constant velocity blocks over the horizon', '', 1, 1000, integer=True
    )
    block_time: float = setting(
        0.1, 'length of one block (horizon = blocks x block_time)', 's', 1e-3, 60.0
    )
    samples_per_block: int = setting(
        2, 'RK4 steps of the sheep model per block (margins sampled)', '', 1, 100, integer=True
    )
    target: float = setting(
        0.05, 'margin the plan aims for; beyond it nothing is gained', 'm', 0.0, 10.0
    )
    rho: float = setting(
        0.05, 'price of leaving the practical pre-positioning', '1/(m/s)^2', 1e-9, 1e9
    )
    trust: float = setting(
        0.5, 'trust region per iteration, fraction of dog_max_speed', '', 1e-3, 10.0
    )
    clearance: float = setting(
        0.005, 'planned dog-sheep distance above the collision radius', 'm', 0.0, 1.0
    )
    collision_price: float = setting(
        100.0, 'price of a metre of planned collision (soft rows)', '', 1e-6, 1e12
    )
    margin_rows: int = setting(
        24, 'lowest sampled margins linearised per iteration', '', 1, 10000, integer=True
    )
    collision_rows: int = setting(
        16, 'closest dog-sheep pairs linearised per iteration', '', 0, 10000, integer=True
    )
    iterations: int = setting(
        1, 'QP iterations per tick at most (real-time iteration: 1)', '', 1, 1000, integer=True
    )
    intercept: bool = setting(
        True, 'also try every dog racing to the most threatening sheep', choices=(True, False)
    )
    budget: float = setting(
        0.012,
        'planning time per tick on the live node; past it the tick keeps the shifted '
        'previous plan (simulated loops count iterations only)',
        's',
        1e-12,
        10.0,
    )
    collision_gain: float = setting(
        20.0,
        'highest gain of the collision barrier, in the plan and, as far as the '
        "plan's first step needs it, in the filter (there at most half the control rate)",
        '',
        1e-3,
        1e3,
    )

    @classmethod
    def from_dict(cls, values: dict | None) -> 'PredictiveSettings':
        """Settings from a config mapping (the ``predictive:`` key)."""
        return settings_from_dict(cls, values, 'predictive')

    def __post_init__(self) -> None:
        check_settings(self, 'predictive')

    @property
    def horizon(self) -> float:
        return self.blocks * self.block_time


@dataclass
class Plan:
    """One tick's plan: velocities per block, how it was obtained, what it predicts."""

    u: np.ndarray  # (blocks, m, 2) dog velocities
    status: str  # 'planned', 'plan_timeout', 'plan_failed'
    iterations: int
    predicted_margin: float  # lowest sampled margin of the plan's rollout [m]
    plan_time: float  # seconds spent


def _capped(x, d, gains, vmax, n_sheep: int, n_dogs: int):
    """The sheep model's velocity (flat), each sheep's speed saturated at ``vmax``."""
    fx = SheepModel().symbolic_velocity(
        ca.reshape(x, 2, n_sheep).T, ca.reshape(d, 2, n_dogs).T, gains
    )
    return ca.vec(cap_speed_symbolic(fx, vmax).T)


def planner_step(n_sheep: int, n_dogs: int) -> ca.Function:
    """(x, d, u, gains, h, vmax) -> x+: one RK4 step of speed-capped sheep, dogs at u.

    ``vmax`` saturates each sheep's velocity (UNBOUNDED_SPEED: the paper's sheep), so
    the plan predicts speed-capped sheep robots as they move.
    """
    x, d = ca.SX.sym('x', 2 * n_sheep), ca.SX.sym('d', 2 * n_dogs)
    u, p, h, vmax = ca.SX.sym('u', 2 * n_dogs), ca.SX.sym('p', 6), ca.SX.sym('h'), ca.SX.sym('v')
    gains = [p[i] for i in range(6)]

    def f(xx, dd):
        return _capped(xx, dd, gains, vmax, n_sheep, n_dogs)

    return ca.Function('planner_step', [x, d, u, p, h, vmax], [rk4_step(f, x, d, u, h)])


@functools.lru_cache(maxsize=None)
def compiled_steps(n_sheep: int, n_dogs: int, compile: str | bool = 'auto'):
    """(RK4 step, velocity with Jacobian, compiled?) for a size, built once per process."""
    fn, compiled = maybe_compile(planner_step(n_sheep, n_dogs), compile)
    jac, _ = maybe_compile(velocity_jacobian(n_sheep, n_dogs), compile)
    return fn, jac, compiled


def velocity_jacobian(n_sheep: int, n_dogs: int) -> ca.Function:
    """(x, d, gains, vmax) -> (f, df/d(x, d)): the speed-capped sheep velocity and its
    dense Jacobian, the pieces of an RK4 step's exact derivative.

    Generated C for the velocity alone is small (about 4 us a call at 10 x 10, seconds
    to compile); the Jacobian of a whole RK4 step was a hundred times larger to run and
    took minutes of gcc per problem size.
    """
    x, d = ca.SX.sym('x', 2 * n_sheep), ca.SX.sym('d', 2 * n_dogs)
    p, vmax = ca.SX.sym('p', 6), ca.SX.sym('v')
    f = _capped(x, d, [p[i] for i in range(6)], vmax, n_sheep, n_dogs)
    return ca.Function(
        'sheep_velocity_jacobian',
        [x, d, p, vmax],
        [f, ca.densify(ca.jacobian(f, ca.vertcat(x, d)))],
    )


class RecedingHorizonPlanner:
    """Plans every tick from the shifted previous plan (see module docstring)."""

    def __init__(
        self,
        n_sheep: int,
        n_dogs: int,
        dog_max_speed: float,
        settings: PredictiveSettings | None = None,
        collision_radius: float = 0.15,
        compile: str | bool = 'auto',
    ) -> None:
        self.settings = s = settings or PredictiveSettings()
        self.n, self.m = int(n_sheep), int(n_dogs)
        self.vmax = float(dog_max_speed)  # the plan's speed cap (see PredictivePolicy)
        self.collision_radius = float(collision_radius)
        fn, jac, self.compiled = compiled_steps(self.n, self.m, compile)
        self._step, self._jac = BufferedFunction(fn), BufferedFunction(jac)
        self.h = s.block_time / s.samples_per_block
        self._eye = np.eye(2 * self.n)
        self.samples = s.blocks * s.samples_per_block
        self.P = 2 * self.m * s.blocks  # plan variables
        # Dog positions are linear in the plan: d_k = d_0 + Dd[k] @ U (U block-major).
        self._block_of = np.repeat(np.arange(s.blocks), s.samples_per_block)
        self._Dd = np.zeros((self.samples + 1, 2 * self.m, self.P))
        for k in range(1, self.samples + 1):
            self._Dd[k] = self._Dd[k - 1]
            b = self._block_of[k - 1]
            self._Dd[k][:, b * 2 * self.m : (b + 1) * 2 * self.m] += self.h * np.eye(2 * self.m)
        self.n_rows = s.margin_rows + s.collision_rows
        self._qp = proxsuite.proxqp.dense.QP(self.P + 2, 0, self.n_rows, True)
        self._qp.settings.eps_abs = 1e-5
        self._qp.settings.max_iter = MAX_QP_ITERATIONS
        self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        self._qp.settings.verbose = False
        self._qp_ready = False
        self.previous: np.ndarray | None = None
        #: The clock ``budget`` is counted on (seconds); None: no time budget, only
        #: ``iterations`` (simulation).  The live node sets its wall clock here.
        self.clock: Callable[[], float] | None = None
        self.zones = np.zeros((0, 3))
        self.pens = np.zeros((0, 3))
        self.set_model(SheepModel())
        self.sheep_max_speed: float | None = None  # None: the paper's unbounded sheep

    # -- configuration ------------------------------------------------------------------
    def set_model(self, model: SheepModel) -> None:
        self.model = model
        self._gains = model.gain_vector()

    def set_geometry(self, zones, pens) -> None:
        """Keep-out discs and keep-in discs as (x, y, r) rows."""
        self.zones = np.asarray(zones, dtype=float).reshape(-1, 3)
        self.pens = np.asarray(pens, dtype=float).reshape(-1, 3)

    def reset(self) -> None:
        """Forget the previous plan (a new run)."""
        self.previous = None

    # -- rollout ---------------------------------------------------------------------------
    def rollout(
        self, sheep: np.ndarray, dogs: np.ndarray, U: np.ndarray, sensitivities: bool = True
    ):
        """Sheep (samples + 1, n, 2), dogs (samples + 1, m, 2), and dx_k/dU
        (samples + 1, 2n, P) under the plan U (blocks, m, 2).

        The states come from the compiled RK4 step; with ``sensitivities`` from the
        same RK4 arithmetic stage by stage, whose exact derivative is chained from the
        compiled velocity Jacobian (``velocity_jacobian``) in numpy.
        """
        K, n2, w = self.samples, 2 * self.n, 2 * self.m
        xs = np.empty((K + 1, n2))
        xs[0] = sheep.ravel()
        flat_u = U.reshape(self.settings.blocks, -1)
        ds = dogs.ravel()[None, :] + self._Dd @ U.reshape(-1)
        if sensitivities:
            S = np.zeros((K + 1, n2, self.P))
            for k in range(K):
                b = self._block_of[k]
                xs[k + 1], fx, fd, fu = self._step_with_jacobian(xs[k], ds[k], flat_u[b])
                S[k + 1] = fx @ S[k] + fd @ self._Dd[k]  # + F_u E_b:
                S[k + 1][:, b * w : (b + 1) * w] += fu
            return xs.reshape(K + 1, self.n, 2), ds.reshape(K + 1, self.m, 2), S
        buf = self._step
        buf.inputs[3][:] = self._gains
        buf.inputs[4][0] = self.h
        buf.inputs[5][0] = self._vmax_sheep()
        for k in range(K):
            buf.inputs[0][:] = xs[k]
            buf.inputs[1][:] = ds[k]
            buf.inputs[2][:] = flat_u[self._block_of[k]]
            xs[k + 1] = buf()[0]
        return xs.reshape(K + 1, self.n, 2), ds.reshape(K + 1, self.m, 2), None

    def _vmax_sheep(self) -> float:
        return compiled_cap(self.sheep_max_speed)

    def _step_with_jacobian(self, x, d, u):
        """One RK4 step (the compiled step's arithmetic) and its exact derivatives
        d x+ / d x, d x+ / d d, d x+ / d u, chained from the four stages' Jacobians."""
        h, n2 = self.h, 2 * self.n
        buf = self._jac
        buf.inputs[2][:] = self._gains
        buf.inputs[3][0] = self._vmax_sheep()

        def stage(xx, dd):
            buf.inputs[0][:] = xx
            buf.inputs[1][:] = dd
            f, jac = buf()
            jac = jac.reshape(n2, -1, order='F')
            return f.copy(), jac[:, :n2].copy(), jac[:, n2:].copy()

        eye = self._eye
        k1, A1, B1 = stage(x, d)
        d2 = d + 0.5 * h * u
        k2, A2, B2 = stage(x + 0.5 * h * k1, d2)
        k3, A3, B3 = stage(x + 0.5 * h * k2, d2)
        k4, A4, B4 = stage(x + h * k3, d + h * u)
        kx2 = A2 @ (eye + 0.5 * h * A1)
        kd2 = 0.5 * h * (A2 @ B1) + B2
        ku2 = 0.5 * h * B2
        kx3 = A3 @ (eye + 0.5 * h * kx2)
        kd3 = 0.5 * h * (A3 @ kd2) + B3
        ku3 = 0.5 * h * (A3 @ ku2) + 0.5 * h * B3
        kx4 = A4 @ (eye + h * kx3)
        kd4 = h * (A4 @ kd3) + B4
        ku4 = h * (A4 @ ku3) + h * B4
        nxt = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return (
            nxt,
            eye + h / 6.0 * (A1 + 2 * kx2 + 2 * kx3 + kx4),
            h / 6.0 * (B1 + 2 * kd2 + 2 * kd3 + kd4),
            h / 6.0 * (2 * ku2 + 2 * ku3 + ku4),
        )

    def margins(self, xs: np.ndarray) -> np.ndarray:
        """(samples + 1, n, zones + pens) margins of every sheep to every boundary."""
        cols = []
        for cx, cy, r in self.zones:
            cols.append(np.hypot(xs[..., 0] - cx, xs[..., 1] - cy) - r)
        for cx, cy, r in self.pens:
            cols.append(r - np.hypot(xs[..., 0] - cx, xs[..., 1] - cy))
        return np.stack(cols, axis=-1) if cols else np.zeros(xs.shape[:-1] + (0,))

    # -- planning --------------------------------------------------------------------------
    def warm_start(self, dogs: np.ndarray, u_ref: np.ndarray, dt: float) -> np.ndarray:
        """The previous plan shifted by one tick ``dt`` (blended between blocks), or U_ref."""
        if self.previous is None:
            return np.repeat(u_ref[None], self.settings.blocks, axis=0)
        a = min(1.0, dt / self.settings.block_time)
        prev = self.previous
        nxt = np.concatenate([prev[1:], prev[-1:]], axis=0)
        return (1.0 - a) * prev + a * nxt

    def plan(self, sheep: np.ndarray, dogs: np.ndarray, u_ref: np.ndarray, dt: float) -> Plan:
        """One tick: up to ``iterations`` linearise-and-QP steps, within ``budget`` seconds
        of ``clock`` when the planner has one.

        Each stage starts only while the budget lasts (a started QP step is finished);
        a tick with no time left keeps the previous plan shifted by one tick.  Without
        a clock (every simulated loop) only ``iterations`` bounds a tick, so a plan is a
        function of its inputs alone, whatever the machine and its load.
        """
        s = self.settings
        began = time.perf_counter()
        clock = self.clock
        start = None if clock is None else clock()

        def time_left() -> bool:
            return clock is None or clock() - start <= s.budget

        U_ref = np.repeat(u_ref[None], s.blocks, axis=0)
        U = self.warm_start(dogs, u_ref, dt)
        status, done, xs_best = 'plan_timeout', 0, None
        if time_left():
            U, merit, xs_best = self._best_start(sheep, dogs, U, U_ref)
        for _ in range(s.iterations):
            if not time_left():
                break
            xs, ds, S = self.rollout(sheep, dogs, U)
            step = self._qp_step(xs, ds, S, U, U_ref)
            if step is None:
                status = 'plan_failed' if done == 0 else status
                break
            # Backtracking on the program's own merit: a step the linearisation oversold
            # is shortened, so the plan never gets worse from one iteration to the next.
            for scale in (1.0, 0.5, 0.25):
                # The QP's box lets a block reach sqrt(2) x the cap on a diagonal: the
                # trial is projected onto the speed disc before it is judged.
                trial = cap_speed((U + scale * step).reshape(-1, 2), self.vmax).reshape(U.shape)
                value, xs_trial = self._merit(sheep, dogs, trial, U_ref)
                if value >= merit:
                    U, merit, xs_best = trial, value, xs_trial
                    break
            done += 1
            status = 'planned'
        if xs_best is None:  # out of time: the shifted plan, unjudged
            xs_best = self.rollout(sheep, dogs, U, sensitivities=False)[0]
        mg = self.margins(xs_best)
        margin = float(mg[1:].min()) if mg.size else np.nan
        self.previous = U
        return Plan(U, status, done, margin, time.perf_counter() - began)

    def _collision_barrier(self, xs, ds, S=None):
        """h = |sheep - dog| - (R + clearance) per sample, and a function giving the
        gradient rows d h[k, i, j] / dU (needs the sensitivities S)."""
        diff = xs[:, :, None, :] - ds[:, None, :, :]  # (K + 1, n, m, 2)
        dist = np.linalg.norm(diff, axis=-1)
        h = dist - (self.collision_radius + self.settings.clearance)

        def grad_of(k, i, j):
            unit = diff[k, i, j] / np.maximum(dist[k, i, j], 1e-9)[:, None]
            r = np.arange(len(k))
            Sx = S[k].reshape(len(k), self.n, 2, self.P)[r, i]
            Dj = self._Dd[k].reshape(len(k), self.m, 2, self.P)[r, j]
            return np.einsum('rc,rcp->rp', unit, Sx - Dj)

        return h, grad_of

    def _decay(self) -> float:
        """exp(-g h): what dh/dt >= -g h (g = collision_gain) lets h shrink to over one
        sample; the filter admits the gain the plan's first step needs, up to g."""
        return float(np.exp(-self.settings.collision_gain * self.h))

    def _best_start(self, sheep, dogs, shifted, U_ref):  # -> (U, merit, its sheep rollout)
        """The best of three linearisation points by the exact merit: the shifted plan,
        the reference, and an intercept (every dog at full speed towards the sheep
        that the shifted plan lets come closest to a boundary, where it does).

        From a distance the margins' sensitivity to a dog is nearly flat (k_D / r^2),
        so one QP step from the shifted plan rarely discovers a race to the flock;
        the intercept start offers it, and the merit decides.
        """
        rolled = self.rollout(sheep, dogs, shifted, sensitivities=False)
        best = (*self._merit(sheep, dogs, shifted, U_ref, rolled), shifted)
        others = [U_ref]
        if self.settings.intercept:
            xs, mg = rolled[0], self.margins(rolled[0])[1:]
            if mg.size:
                k, i, _ = np.unravel_index(int(np.argmin(mg)), mg.shape)
                heading = xs[k + 1, i] - dogs
                dist = np.maximum(np.linalg.norm(heading, axis=1, keepdims=True), 1e-9)
                others.append(
                    np.repeat((self.vmax * heading / dist)[None], self.settings.blocks, axis=0)
                )
        for U in others:
            value, xs = self._merit(sheep, dogs, U, U_ref)
            if value > best[0]:
                best = (value, xs, U)
        return best[2], best[0], best[1]

    def _merit(self, sheep, dogs, U, U_ref, rolled=None) -> tuple[float, np.ndarray]:
        """The program's objective at U with the soft rows priced in (higher is better),
        and the sheep rollout it was judged on (``rolled``: a rollout of U to reuse)."""
        s = self.settings
        xs, ds, _ = (
            rolled if rolled is not None else self.rollout(sheep, dogs, U, sensitivities=False)
        )
        mg = self.margins(xs)[1:]
        value = min(float(mg.min()), s.target) if mg.size else 0.0
        if s.collision_rows:
            h, _ = self._collision_barrier(xs, ds)
            resid = h[1:] - self._decay() * h[:-1]
            value -= s.collision_price * max(0.0, -float(resid.min()))
        return value - 0.5 * s.rho * float(np.sum((U - U_ref) ** 2)), xs

    def _margin_rows(self, xs, S) -> tuple | None:
        """The zone rows of the linearised program: m_r + g_r . dU >= t, as
        -g_r . dU + t <= m_r, for the ``margin_rows`` lowest margins of the plan."""
        s, P = self.settings, self.P
        mg = self.margins(xs)[1:]  # samples 1..K
        if not mg.size:
            return None
        flat = mg.reshape(-1)
        pick = np.argsort(flat)[: s.margin_rows]
        k, i, z = np.unravel_index(pick, mg.shape)
        centres = np.concatenate([self.zones, self.pens])[:, :2]
        sign = np.where(z < len(self.zones), 1.0, -1.0)
        rel = xs[k + 1, i] - centres[z]
        unit = rel / np.maximum(np.linalg.norm(rel, axis=1), 1e-9)[:, None]
        Sx = S[k + 1].reshape(len(pick), self.n, 2, P)[np.arange(len(pick)), i]
        grad = sign[:, None] * np.einsum('rc,rcp->rp', unit, Sx)
        row = np.c_[-grad, np.ones(len(pick)), np.zeros(len(pick))]
        return row, np.full(len(pick), -INF), flat[pick]

    def _collision_rows(self, xs, ds, S) -> tuple | None:
        """Collision rows, in the discrete form of the CBF-QP's own collision barrier
        h = |sheep - dog| - R:  h_{k+1} >= exp(-g h) h_k at g = collision_gain (soft,
        slack sigma), so the plan asks for no approach the filter would refuse."""
        s = self.settings
        if not s.collision_rows:
            return None
        h, grad_of = self._collision_barrier(xs, ds, S)
        decay = self._decay()
        resid = h[1:] - decay * h[:-1]  # (K, n, m)
        flat = resid.reshape(-1)
        pick = np.argsort(flat)[: s.collision_rows]
        pick = pick[h[1:].reshape(-1)[pick] < 0.3]
        if not len(pick):
            return None
        k, i, j = np.unravel_index(pick, resid.shape)
        grad = grad_of(k + 1, i, j) - decay * grad_of(k, i, j)
        row = np.c_[-grad, np.zeros(len(pick)), -np.ones(len(pick))]
        return row, np.full(len(pick), -INF), flat[pick]

    def _qp_step(self, xs, ds, S, U, U_ref) -> np.ndarray | None:
        """The linearised program around U: a plan step (blocks, m, 2), or None."""
        s, P = self.settings, self.P
        parts = [r for r in (self._margin_rows(xs, S), self._collision_rows(xs, ds, S)) if r]
        if not parts:
            return None  # nothing to improve on
        rows, lo, hi = zip(*parts)
        C = np.concatenate(rows)
        lower, u = np.concatenate(lo), np.concatenate(hi)
        # Unit rows: the same feasible set, tolerances in metres, steady iteration counts.
        norm = np.maximum(np.linalg.norm(C, axis=1), 1e-9)
        C, u = C / norm[:, None], u / norm
        pad = self.n_rows - len(C)
        C = np.r_[C, np.zeros((pad, P + 2))]
        lower, u = np.r_[lower, np.full(pad, -INF)], np.r_[u, np.full(pad, INF)]
        H = np.zeros((P + 2, P + 2))
        H[np.arange(P), np.arange(P)] = s.rho
        H[P, P] = H[P + 1, P + 1] = 1e-3  # a little curvature keeps ProxSuite's ALM brisk
        g = np.zeros(P + 2)
        g[:P] = s.rho * (U - U_ref).reshape(-1)
        g[P] = -1.0
        g[P + 1] = s.collision_price
        trust = s.trust * self.vmax
        flat = U.reshape(-1)
        # Finite bounds on t and sigma (ProxSuite's infeasibility test misfires on 1e20).
        box_lo = np.r_[np.maximum(-self.vmax - flat, -trust), -BIG, 0.0]
        box_hi = np.r_[np.minimum(self.vmax - flat, trust), s.target, BIG]
        box_lo = np.minimum(box_lo, box_hi)
        if not (np.isfinite(C).all() and np.isfinite(u).all()):
            return None
        qp = self._qp
        if not self._qp_ready:
            qp.init(H, g, None, None, C, lower, u, box_lo, box_hi)
            self._qp_ready = True
        else:
            qp.update(H, g, None, None, C, lower, u, box_lo, box_hi)
        qp.solve()
        # Any finite answer is only a proposal: plan() accepts it only if the exact rollout
        # says the merit did not fall, so an inexact QP (iteration cap, a spurious
        # infeasibility verdict) costs quality, never safety or a worse plan.
        x = qp.results.x[:P]
        if not np.isfinite(x).all():
            return None
        return x.reshape(U.shape)
