"""The planning oracle: the best dog trajectories an offline optimiser finds for one run.

A closed-loop controller sees one tick at a time.  To tell runs lost to control
from runs no dogs could win, this module plans the dogs' velocities over the
first ``horizon`` seconds of a run with full knowledge of the sheep model
(``sheepdynamics``), solved as one nonlinear program by IPOPT through CasADi:

    max  s   over the dogs' velocities u_0 .. u_{K-1} (zero-order hold, the
             controller's period) and the sampled sheep states x_1 .. x_K
    s.t. x_{k+1} = RK4(x_k, dogs_k, u_k)         (multiple shooting, one tick each)
         |u_jk| <= dog_max_speed                 (the study's speed cap)
         |x_ik - dog_jk| >= collision radius     (no dog-sheep collision)
         margin of x_ik to every zone (pen) >= s, s <= target_margin

After the horizon the practical controller takes over, closed loop, for the rest of
the run.  The plan is *replayed in the study's simulator* (``simulate``, the same
sub-steps and speed cap) and counts as a defence only if that run succeeds
without a collision, so a win is a real, reproducible run: it proves the run
could be won.  A loss proves nothing (the program is nonconvex and IPOPT finds
a local optimum from each warm start; ``best_defence`` tries three), so the
oracle's success rate is a lower bound on what is achievable, not an upper one,
and its gap to the practical controller is what better control could still gain.

``herding_oracle --study DIR`` runs it on the lost runs of a finished study
(seeds and config from DIR/results.csv and summary.json).

On the table (the ``arena`` family: robots, capped sheep, motion capture, walls) the
program is the same with the robots' terms: the sheep are rolled forward capped at
``sheep_max_speed`` (the predictive planner's step), the dogs' velocity changes every
``ROBOT_PLAN_STEP`` s (a 30 s run would be 1,500 nodes at 50 Hz), at most
``ROBOT_PLAN_SPEED`` of their cap, inside the wall rows' box and at the controller's
collision clearance; the replay runs the full robot loop and steers the dogs towards
the plan's positions (``TRACK_GAIN``), since unicycles behind noisy, late motion
capture do not follow velocities open loop.

One program, two solvers.  The predictive controller (core/planner.py) plans the
same program online: sheep margins against a level it maximises, the speed cap,
the dog-sheep clearance, the same sheep model and RK4 step.  The oracle keeps its
own solver on purpose: its job is to find a defence whenever one exists, so it
solves to convergence (IPOPT, exact Hessian, every tick a shooting node, three
warm starts), where the online planner takes one time-budgeted QP step per tick.
And its plan is replayed open loop, not through the CBF-QP: the predictive
controller's plan must pass the collision barrier's rate condition
(d/dt h >= -gamma h), which the oracle's plans are free to break, so some of the
oracle's wins (a dog standing its ground in front of a charging sheep) are out of
reach of any controller whose last word is that barrier at gamma = 5
(docs/results/predictive.md measures this).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from herding_ros.cli import OneLineParser
from herding_ros.core.barriers import ArenaWalls
from herding_ros.core.limits import cap_speed
from herding_ros.core.planner import planner_step
from herding_ros.core.result import ControlResult
from herding_ros.sim.head_start import flock_arrival
from herding_ros.sim.scenario import Scenario
from herding_ros.sim.simulation import Trajectory, sheep_rk4, simulate
from herding_ros.study.backends import map_in_order
from herding_ros.study.montecarlo import Progress, _int_list
from herding_ros.study.results import read_rows
from herding_ros.study.tables import grid
from herding_ros.study.tasks import COMPILED, Task, simulate_task

#: Stop improving once every sampled sheep is this far outside every zone [m].
TARGET_MARGIN = 0.05
#: Planned dog-sheep clearance above the collision radius, against the replay's sub-steps [m].
CLEARANCE = 0.005
#: Seconds between a robot plan's velocity changes (robot-aware plans, off the paper's agents).
ROBOT_PLAN_STEP = 0.1
#: A robot plan keeps this share of the dogs' cap, the rest left to follow it under noise.
ROBOT_PLAN_SPEED = 0.9
#: Gain [1/s] with which a replayed robot plan corrects the dogs towards its positions.
TRACK_GAIN = 2.0


@dataclass
class OraclePlan:
    """One planned defence and its replay."""

    u: np.ndarray  # (K, m, 2) planned dog velocities, one per tick
    planned_margin: float  # s of the program (> 0: the plan keeps every sheep out)
    solver_status: str  # IPOPT's return status
    solve_time: float  # seconds
    replay: Trajectory  # the plan, then the practical controller, simulated

    @property
    def defended(self) -> bool:
        """The replayed run kept the flock out (in) with no dog-sheep collision."""
        return bool(self.replay.metrics['success'] and not self.replay.metrics['collided'])


def tick_map(scenario: Scenario, substeps: int = 1, block: int = 1) -> ca.Function:
    """(sheep, dogs, u) -> sheep ``block`` control periods later, ``substeps`` RK4 steps each.

    One RK4 step per 20 ms tick is enough for the oracle: the stiffest term, the
    dog repulsion at the collision radius, has rate 2 k_D / R^3 ~ 47 /s, well
    inside RK4's stability limit at h = 0.02 s; the replay with the study's 10
    sub-steps is what decides, and a test checks that the two agree.  Sheep with a
    speed cap (``sheep_max_speed``: the arena's robots) are rolled forward capped,
    with the predictive planner's step, so a plan does not count on a push the
    robots cannot follow.
    """
    n, m = len(scenario.sheep), len(scenario.dogs)
    gains = ca.DM(scenario.model.gain_vector())
    h = 1.0 / scenario.control_rate / substeps
    if scenario.sheep_max_speed is None:
        rk4 = sheep_rk4(scenario.model, n, m)

        def step(x, d, u):
            return rk4(x, d, u, gains, h)
    else:
        capped, cap = planner_step(n, m), float(scenario.sheep_max_speed)

        def step(x, d, u):
            return capped(x, d, u, gains, h, cap)

    x0, d0, u = ca.SX.sym('x', 2 * n), ca.SX.sym('d', 2 * m), ca.SX.sym('u', 2 * m)
    x, d = x0, d0
    for _ in range(substeps * block):
        x, d = step(x, d, u), d + h * u
    return ca.Function('tick', [x0, d0, u], [x])


def plan_defence(
    scenario: Scenario,
    horizon: float = 1.0,
    warm_start: np.ndarray | None = None,
    max_iter: int = 300,
    integrator=None,
    controller=None,
    plan_step: float | None = None,
) -> OraclePlan:
    """Plan the dogs over ``horizon`` s, then replay the plan and the practical controller.

    ``warm_start`` is a (>= K, m, 2) sequence of dog velocities to start IPOPT from
    (default: the practical controller's own run of this scenario); ``integrator``
    and ``controller`` (a practical HerdingController of this size) may be reused.
    ``plan_step``: seconds between the plan's velocity changes (None: one control
    tick for the paper's agents, ``ROBOT_PLAN_STEP`` on the arena, where runs are
    decided over tens of seconds and a plan of every tick would be 1,500 nodes).
    """
    if scenario.dog_max_speed is None:
        raise ValueError('the oracle plans for speed-capped dogs: set dog_max_speed')
    if not (np.isfinite(horizon) and horizon > 0):
        raise ValueError(f'horizon must be a positive number of seconds, got {horizon!r}')
    if not (scenario.zones or scenario.pens):
        raise ValueError('the oracle needs a zone or a pen to defend')
    practical = scenario.with_(controller='practical')
    dt = 1.0 / scenario.control_rate
    block = plan_block(scenario, plan_step)
    K = max(1, min(scenario.ticks // block, int(round(horizon / (dt * block)))))
    m = len(scenario.dogs)
    if warm_start is None:
        warm_start = simulate(practical, practical.policy(controller), integrator).dog_velocity
    guess = np.zeros((K * block, m, 2))
    guess[: min(K * block, len(warm_start))] = np.asarray(warm_start, dtype=float)[: K * block]
    guess = guess.reshape(K, block, m, 2).mean(axis=1)
    start = time.perf_counter()
    u, margin, status = _solve(scenario, K, guess, max_iter, block)
    solve_time = time.perf_counter() - start
    u = np.repeat(u, block, axis=0)
    track = None if scenario.ideal else _planned_positions(scenario, u)
    replay = simulate(
        practical, _PlanThenPolicy(u, practical.policy(controller), track), integrator
    )
    return OraclePlan(u, margin, status, solve_time, replay)


def plan_block(scenario: Scenario, plan_step: float | None = None) -> int:
    """Control ticks per planned velocity (at least 1)."""
    if plan_step is None:
        if scenario.ideal:
            return 1
        plan_step = ROBOT_PLAN_STEP
    if not (np.isfinite(plan_step) and plan_step > 0):
        raise ValueError(f'plan step must be a positive number of seconds, got {plan_step!r}')
    return max(1, int(round(plan_step * scenario.control_rate)))


def _planned_positions(scenario: Scenario, u: np.ndarray) -> np.ndarray:
    """(ticks + 1, m, 2) offset points the plan's velocities take the dogs to."""
    dt = 1.0 / scenario.control_rate
    start = np.asarray(scenario.dogs, dtype=float)[None]
    return np.concatenate([start, start + dt * np.cumsum(u, axis=0)])


def best_defence(
    scenario: Scenario,
    horizons=(1.0,),
    integrator=None,
    controller=None,
    max_iter: int = 300,
    practical_run: np.ndarray | None = None,
    plan_step: float | None = None,
) -> tuple[OraclePlan, list[dict]]:
    """Several starts of ``plan_defence``; the first plan that defends, else the best one.

    The program is nonconvex, and which horizon and warm start find a defence
    differs from run to run, so each horizon is tried from three runs: the
    practical controller's, the parked baseline's (dogs straight to the zone) and
    an intercept (dogs straight to where the undisturbed flock first breaches).
    ``practical_run``: that controller's dog velocities, if already simulated.
    Returns the chosen plan and one record per attempt.
    """
    practical = scenario.with_(controller='practical')
    starts = {
        'practical': practical_run
        if practical_run is not None
        else simulate(practical, practical.policy(controller), integrator).dog_velocity,
        'parked': simulate(
            scenario, scenario.with_(controller='parked').policy(), integrator
        ).dog_velocity,
        'intercept': _intercept(scenario, integrator),
    }
    best, attempts = None, []
    for name, guess in starts.items():
        for horizon in horizons:
            plan = plan_defence(
                scenario, horizon, guess, max_iter, integrator, controller, plan_step
            )
            attempts.append(
                {
                    'warm_start': name,
                    'horizon': horizon,
                    'defended': plan.defended,
                    'planned_margin': plan.planned_margin,
                    'solver_status': plan.solver_status,
                    'solve_time': plan.solve_time,
                }
            )
            if best is None or _rank(plan) > _rank(best):
                best = plan
            if plan.defended:
                return plan, attempts
    return best, attempts


def _intercept(scenario: Scenario, integrator=None) -> np.ndarray:
    """(ticks, m, 2) velocities taking every dog at full speed to the flock's first breach."""
    ticks = scenario.ticks
    dogs = np.asarray(scenario.dogs, dtype=float)
    point = flock_arrival(scenario, integrator).point
    if point is None:
        return np.zeros((ticks, len(dogs), 2))
    dt, vmax = 1.0 / scenario.control_rate, float(scenario.dog_max_speed)
    out = np.empty((ticks, len(dogs), 2))
    for k in range(ticks):
        out[k] = cap_speed((point - dogs) / dt, vmax)
        dogs = dogs + dt * out[k]
    return out


def _rank(plan: OraclePlan) -> tuple:
    """Defended first, then the replay's closest approach to a boundary."""
    margin = plan.replay.metrics['closest_zone_margin']
    return (plan.defended, -np.inf if margin is None else margin)


def _solve(scenario: Scenario, K: int, guess: np.ndarray, max_iter: int, block: int = 1):
    """The nonlinear program of the module docstring; (u, s, IPOPT status).

    Dog positions are variables too, tied by the linear d_{k+1} = d_k + dt u_k, so
    that every constraint touches one node (the Hessian stays block-sparse), and the
    nodes are one mapped CasADi function, differentiated once: written tick by tick
    with positions as sums of velocities the program took ~8 s to build at 2 x 2.
    Each node spans ``block`` control ticks.  Off the paper's agents (robots, capped
    sheep, walls) the plan also keeps the dogs inside the wall rows' box, keeps the
    controller's collision clearance (radius plus latency margin) and leaves
    ``1 - ROBOT_PLAN_SPEED`` of the cap to the replay's tracking.
    """
    n, m = len(scenario.sheep), len(scenario.dogs)
    dt = block / scenario.control_rate
    step = tick_map(scenario, 1, block)
    robots = not scenario.ideal
    vmax = float(scenario.dog_max_speed) * (ROBOT_PLAN_SPEED if robots else 1.0)
    radius = (
        scenario.collision_clearance if robots else scenario.collision_radius or scenario.r_s
    ) + CLEARANCE
    radii = [r for _, _, r in scenario.zones + scenario.pens]
    target = min(TARGET_MARGIN, 0.5 * min(radii))
    x0, d0 = np.asarray(scenario.sheep, float).ravel(), np.asarray(scenario.dogs, float).ravel()

    opti = ca.Opti()
    U = opti.variable(2 * m, K)
    X = opti.variable(2 * n, K)  # sheep after nodes 1 .. K
    s = opti.variable()
    D = opti.variable(2 * m, K)  # dogs after nodes 1 .. K (local: a sparse Hessian)
    x_before = ca.horzcat(ca.DM(x0), X[:, : K - 1])
    d_before = ca.horzcat(ca.DM(d0), D[:, : K - 1])
    opti.subject_to(ca.vec(d_before + dt * U - D) == 0)
    opti.subject_to(ca.vec(step.map(K)(x_before, d_before, U) - X) == 0)
    opti.subject_to(ca.vec(ca.sum1(ca.reshape(U, 2, m * K) ** 2)) <= vmax**2)
    opti.subject_to(
        ca.vec(_tick_constraints(scenario, radius).map(K)(X, D, ca.repmat(s, 1, K))) >= 0
    )
    if robots and scenario.arena is not None:
        xlo, xhi, ylo, yhi = ArenaWalls(scenario.arena, scenario.wall_margin).parameters()
        opti.subject_to(opti.bounded(xlo, ca.vec(D[0::2, :]), xhi))
        opti.subject_to(opti.bounded(ylo, ca.vec(D[1::2, :]), yhi))
    opti.subject_to(opti.bounded(-0.99 * min(radii), s, target))
    opti.minimize(-s)
    for var, value in zip((U, X, D, s), _initial(step, x0, d0, guess, dt)):
        opti.set_initial(var, value)
    opti.solver(
        'ipopt', {'print_time': False}, {'print_level': 0, 'max_iter': int(max_iter), 'sb': 'yes'}
    )
    try:
        sol = opti.solve()
    except RuntimeError:  # not converged: the last iterate is still a plan
        sol = opti.debug
    status = str(sol.stats().get('return_status', 'unknown'))
    u = np.array(sol.value(U)).reshape(2 * m, K).T.reshape(K, m, 2)
    if not np.isfinite(u).all():
        u = guess  # never replay NaN velocities
    return u, float(sol.value(s)), status


def _initial(step: ca.Function, x0, d0, guess: np.ndarray, dt: float) -> tuple:
    """Initial U, X, D and s of the program from the warm start ``guess`` (K, m, 2):
    the sheep and dog states it drives to."""
    K, m = guess.shape[0], guess.shape[1]
    xg, dg, x_guess = x0, d0, []
    for k in range(K):
        xg = np.array(step(xg, dg, guess[k].ravel())).ravel()
        dg = dg + dt * guess[k].ravel()
        x_guess.append(xg)
    flat = guess.reshape(K, 2 * m)
    return flat.T, np.array(x_guess).T, (d0 + dt * np.cumsum(flat, axis=0)).T, 0.0


def _tick_constraints(scenario: Scenario, radius: float) -> ca.Function:
    """(sheep, dogs, s) -> values >= 0: zone (pen) margins beyond s, collision clearances."""
    n, m = len(scenario.sheep), len(scenario.dogs)
    x, d, s = ca.SX.sym('x', 2 * n), ca.SX.sym('d', 2 * m), ca.SX.sym('s')
    xs, xd = ca.reshape(x, 2, n), ca.reshape(d, 2, m)
    rows = []
    for cx, cy, r in scenario.zones:
        rows.append(((xs[0, :] - cx) ** 2 + (xs[1, :] - cy) ** 2 - (r + s) ** 2).T)
    for cx, cy, r in scenario.pens:
        rows.append(((r - s) ** 2 - (xs[0, :] - cx) ** 2 - (xs[1, :] - cy) ** 2).T)
    for j in range(m):
        rows.append(((xs[0, :] - xd[0, j]) ** 2 + (xs[1, :] - xd[1, j]) ** 2 - radius**2).T)
    return ca.Function('tick_constraints', [x, d, s], [ca.vertcat(*rows)])


class _PlanThenPolicy:
    """Replays planned velocities for their ticks, then hands over to ``policy``.

    ``track``: the plan's dog positions per tick (robot replays), towards which the
    replay corrects at ``TRACK_GAIN``: a unicycle, motion capture's latency and the
    wheels do not follow velocities exactly, and an open-loop plan drifts.
    """

    def __init__(self, u: np.ndarray, policy, track: np.ndarray | None = None) -> None:
        self.u, self.policy, self.track, self.k = u, policy, track, 0

    @property
    def controller(self):
        """The handover policy's controller (the arena loop shows it the robots' bodies)."""
        return getattr(self.policy, 'controller', None)

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        k, self.k = self.k, self.k + 1
        if k < len(self.u):
            u = self.u[k].copy()
            if self.track is not None:
                u = u + TRACK_GAIN * (self.track[k] - np.asarray(dog_xy, dtype=float))
            return ControlResult(u, status='planned')
        return self.policy(sheep_xy, dog_xy)


# -- command line: the oracle on a finished study's lost runs --------------------------
ORACLE_COLUMNS = [
    'scenario',
    'n_sheep',
    'n_dogs',
    'run',
    'seed',
    'head_start',
    'practical_success',
    'planned',
    'defended',
    'planned_margin',
    'closest_zone_margin',
    'closest_dog_sheep',
    'max_dog_speed',
    'warm_start',
    'attempts',
    'solve_time',
    'error',
]


def oracle_row(
    row: dict,
    config: dict,
    horizons=(1.0,),
    max_iter: int = 300,
    draw: Path | None = None,
    plan_step: float | None = None,
) -> dict:
    """The oracle's record of one practical run of a study (planned only if it was lost).

    ``draw``: a folder for a picture of every defended plan's replay; ``plan_step`` as
    in ``plan_defence``.
    """
    out = {k: row.get(k) for k in ('scenario', 'n_sheep', 'n_dogs', 'run', 'seed', 'head_start')}
    out.update(practical_success=bool(row['success']), planned=False, defended=bool(row['success']))
    if row['success']:
        return out
    task = Task(
        row['scenario'],
        'practical',
        int(row['n_sheep']),
        int(row['n_dogs']),
        True,
        int(row['run']),
        int(row['seed']),
    )
    try:
        scenario, traj, policy = simulate_task(task, config)
        integrator = COMPILED.integrator(scenario)
        plan, attempts = best_defence(
            scenario,
            horizons,
            integrator,
            policy.controller,
            max_iter,
            practical_run=traj.dog_velocity,
            plan_step=plan_step,
        )
    except (ValueError, RuntimeError) as exc:
        return {**out, 'planned': True, 'defended': False, 'error': str(exc)}
    chosen = next((a for a in attempts if a['defended']), attempts[-1])
    if draw is not None and plan.defended:
        _draw(Path(draw), task, scenario, plan, chosen)
    return {**out, **_planned(plan, chosen, attempts)}


def _draw(folder: Path, task: Task, scenario, plan, chosen: dict) -> None:
    """A picture of a defended plan's replay."""
    from herding_ros.sim.plotting import plot_trajectory

    plot_trajectory(
        scenario,
        plan.replay,
        folder / f'oracle_{task.scenario}_{task.n_sheep}v{task.n_dogs}_{task.seed}.png',
        title=f'{task.scenario} {task.n_sheep} v {task.n_dogs}, seed {task.seed}: '
        f'planned {chosen["horizon"]:g} s, then practical',
    )


def _planned(plan, chosen: dict, attempts: list[dict]) -> dict:
    """The oracle's fields of a planned run."""
    metrics = plan.replay.metrics
    return dict(
        planned=True,
        defended=plan.defended,
        planned_margin=plan.planned_margin,
        closest_zone_margin=metrics['closest_zone_margin'],
        closest_dog_sheep=metrics['closest_dog_sheep'],
        max_dog_speed=metrics['max_dog_speed'],
        warm_start=chosen['warm_start'] if plan.defended else None,
        attempts=len(attempts),
        solve_time=sum(a['solve_time'] for a in attempts),
        error=metrics['error'],
    )


def oracle_table(rows: list[dict], others: dict | None = None) -> str:
    """Per cell: runs, won by practical, [by each of ``others``], by practical or a plan;
    then totals by head start.  ``others``: controller -> {(n, m, run): success}."""
    others = others or {}
    cells: dict = {}
    for r in rows:
        key = (int(r['n_sheep']), int(r['n_dogs']))
        c = cells.setdefault(
            key, {'runs': 0, 'practical': 0, 'plan': 0, **dict.fromkeys(others, 0)}
        )
        c['runs'] += 1
        c['practical'] += bool(r['practical_success'])
        c['plan'] += bool(r['defended'])
        for name, won in others.items():
            c[name] += won.get((key[0], key[1], int(r['run'])), False)
    sheep = sorted({k[0] for k in cells})
    dogs = sorted({k[1] for k in cells})
    names = ['practical', *others, 'plan']

    def entry(n, m):
        c = cells.get((n, m))
        return '-' if c is None else ' / '.join(str(c[k]) for k in names) + f' of {c["runs"]}'

    label = ' / '.join(['practical', *others, 'practical or an oracle plan'])
    lines = [f'Runs won: {label}, of the runs tried', '']
    lines += grid(sheep, dogs, entry) + ['']
    for side, keep in (
        ('some dog can get there first', lambda h: h >= 0),
        ('no dog can', lambda h: h < 0),
    ):
        sel = [r for r in rows if r.get('head_start') is not None and keep(float(r['head_start']))]
        keys = [(int(r['n_sheep']), int(r['n_dogs']), int(r['run'])) for r in sel] if others else []
        extra = ''.join(
            f', {name} {sum(won.get(k, False) for k in keys)}' for name, won in others.items()
        )
        lines.append(
            f'Head start {side}: {len(sel)} runs, practical won '
            f'{sum(bool(r["practical_success"]) for r in sel)}{extra}, practical or a '
            f'plan {sum(bool(r["defended"]) for r in sel)}.'
        )
    return '\n'.join(lines) + '\n'


def _oracle_worker(args):
    index, row, config, horizons, max_iter, draw, plan_step = args
    return index, oracle_row(row, config, horizons, max_iter, draw, plan_step)


def build_parser() -> OneLineParser:
    """herding_oracle's options."""
    p = OneLineParser(prog='herding_oracle', description=__doc__.split('\n')[0])
    p.add_argument(
        '--study',
        required=True,
        help='a herding_montecarlo output folder with practical, collision-on runs',
    )
    p.add_argument('--sheep', type=_int_list, default=None, help='cells to plan (default: all)')
    p.add_argument('--dogs', type=_int_list, default=None)
    p.add_argument('--runs', type=int, default=None, help='the first RUNS runs of each cell')
    p.add_argument(
        '--head-start-only',
        action='store_true',
        help='only the runs in which some dog can get there first (head start >= 0): '
        'on the table a plan takes minutes',
    )
    p.add_argument(
        '--horizon',
        type=float,
        action='append',
        default=None,
        help='planning horizon in s (repeat to try several; default 1.0)',
    )
    p.add_argument(
        '--plan-step',
        type=float,
        default=None,
        help='seconds between planned velocity changes (default: one control tick '
        f"for the paper's agents, {ROBOT_PLAN_STEP:g} s for robots on the table)",
    )
    p.add_argument('--max-iter', type=int, default=300)
    p.add_argument('--workers', type=int, default=1)
    p.add_argument(
        '--out', default=None, help='folder for oracle.csv, oracle.md (default: --study)'
    )
    p.add_argument(
        '--draw',
        metavar='DIR',
        default=None,
        help='draw every defended plan (oracle_<family>_<n>v<m>_<seed>.png)',
    )
    return p


def _check(p, args) -> tuple:
    """The horizons; every bad option ends here with one line, exit 2."""
    horizons = tuple(args.horizon or [1.0])
    if any(not (np.isfinite(h) and h > 0) for h in horizons):
        p.error(f'--horizon must be > 0, got {horizons}')
    if args.plan_step is not None and not (np.isfinite(args.plan_step) and args.plan_step > 0):
        p.error(f'--plan-step must be > 0, got {args.plan_step}')
    for flag, value in (
        ('--workers', args.workers),
        ('--max-iter', args.max_iter),
        ('--runs', args.runs),
    ):
        if value is not None and value < 1:
            p.error(f'{flag} must be >= 1, got {value}')
    return horizons


def _chosen_rows(p, args, rows: list) -> tuple[list, dict]:
    """(the practical runs to plan, the study's other controllers' outcomes on them)."""

    def chosen(r):
        return (
            r['collision']
            and (r.get('model') or 'known') == 'known'
            and (args.sheep is None or r['n_sheep'] in args.sheep)
            and (args.dogs is None or r['n_dogs'] in args.dogs)
            and (args.runs is None or r['run'] < args.runs)
            and (
                not args.head_start_only
                or (r.get('head_start') is not None and r['head_start'] >= 0)
            )
        )

    # The study's other controllers on the same runs, shown beside the plans.
    others: dict = {}
    for r in rows:
        if r['controller'] not in ('practical', 'parked', 'paper') and chosen(r):
            others.setdefault(r['controller'], {})[(r['n_sheep'], r['n_dogs'], r['run'])] = bool(
                r['success']
            )
    rows = [r for r in rows if r['controller'] == 'practical' and chosen(r)]
    if not rows:
        p.error(
            'no practical, collision-on runs of the study match '
            '--sheep/--dogs/--runs/--head-start-only'
        )
    return rows, others


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    horizons = _check(p, args)
    study = Path(args.study)
    try:
        rows = read_rows(study / 'results.csv')
        config = json.loads((study / 'summary.json').read_text())['config']
    except (OSError, KeyError, ValueError) as exc:
        p.error(f'--study: {exc}')
    rows, others = _chosen_rows(p, args, rows)
    if args.draw:
        Path(args.draw).mkdir(parents=True, exist_ok=True)
    jobs = [
        (i, r, config, horizons, args.max_iter, args.draw, args.plan_step)
        for i, r in enumerate(rows)
    ]
    start = time.perf_counter()
    results = map_in_order(_oracle_worker, jobs, args.workers, Progress(len(jobs)))
    elapsed = time.perf_counter() - start
    out = Path(args.out) if args.out else study
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'oracle.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=ORACLE_COLUMNS)
        writer.writeheader()
        writer.writerows({k: r.get(k) for k in ORACLE_COLUMNS} for r in results)
    command = 'herding_oracle ' + ' '.join(argv if argv is not None else sys.argv[1:])
    text = f'Command: `{command}`\n\n' + oracle_table(results, others)
    (out / 'oracle.md').write_text(text)
    print(text)
    print(
        f'{sum(r["planned"] for r in results)} runs planned in {elapsed:.1f} s; outputs in {out}/'
    )
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
