"""The predictive controller: a receding-horizon plan filtered by the practical CBF-QP."""

import itertools

import numpy as np
import pytest

from herding_ros import HerdingController, ProtectedZone, SheepModel
from herding_ros.control.predictive import PredictivePolicy, PredictiveSettings
from herding_ros.control.registry import KINDS, ControlSpec
from herding_ros.core.barriers import ArenaWalls
from herding_ros.core.planner import RecedingHorizonPlanner
from herding_ros.core.row_modifiers import BodyRows, CollisionGainWindow
from herding_ros.sim.simulation import simulate
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed
from herding_ros.study.montecarlo import main as montecarlo

MODEL = SheepModel(k_s=0.4, k_g=0.8, k_d=0.1, r_s=0.2, goal=(0.3, -0.1))


def _transit(n, m, run, controller='predictive', **changes):
    cfg = load_config(['experiments/speed_limited.yaml'], [], 'transit')
    sc = random_scenario('transit', n, m, run_seed(0, n, m, run), cfg, controller=controller)
    return sc.with_(**changes) if changes else sc


@pytest.mark.parametrize('cap', [None, 0.4])
def test_plan_sensitivities_match_finite_differences(cap):
    rng = np.random.default_rng(1)
    xs, xd = rng.uniform(-1, 1, (5, 2)), rng.uniform(-1, 1, (3, 2))
    planner = RecedingHorizonPlanner(5, 3, 1.0, collision_radius=0.2)
    planner.set_model(MODEL)
    planner.sheep_max_speed = cap
    U = rng.uniform(-1, 1, (10, 3, 2))
    X, _, S = planner.rollout(xs, xd, U)
    for j in (0, 7, 30, 59):
        dU = np.zeros(U.size)
        dU[j] = 1e-6
        X2, _, _ = planner.rollout(xs, xd, U + dU.reshape(U.shape), sensitivities=False)
        fd = (X2 - X).reshape(len(X), -1) / 1e-6
        assert np.abs(fd - S[:, :, j]).max() < 1e-4 * max(1.0, np.abs(fd).max()), j


def test_the_plan_respects_the_speed_cap_and_does_not_plan_collisions():
    sc = _transit(2, 2, 7)
    policy = sc.policy()
    planner = policy.planner
    worst_gap = np.inf
    traj_states = []

    def record(xs, xd):
        out = policy(xs, xd)
        plan = policy.last_plan
        assert np.linalg.norm(plan.u, axis=-1).max() <= planner.vmax + 1e-9
        xsr, dsr, _ = planner.rollout(xs, xd, plan.u, sensitivities=False)
        gap = np.linalg.norm(xsr[:, :, None] - dsr[:, None], axis=-1).min()
        traj_states.append(gap)
        return out

    record.controller = policy.controller
    traj = simulate(sc.with_(duration=1.5), record)
    worst_gap = min(traj_states)
    assert worst_gap >= planner.collision_radius - 0.01
    assert not traj.metrics['collided']
    assert np.linalg.norm(traj.dog_velocity, axis=-1).max() <= sc.dog_max_speed + 1e-9


def test_without_a_clock_only_iterations_bound_a_tick():
    """Simulated loops leave the planner without a clock: a tick is then a function of
    its inputs alone, however small the budget (the study's rows may not depend on
    the machine's speed)."""
    sc = _transit(2, 2, 3)
    policy = sc.policy()
    assert policy.planner.clock is None
    policy.planner.settings = PredictiveSettings(budget=1e-12)
    xs, xd = np.array(sc.sheep), np.array(sc.dogs)
    out = policy(xs, xd)
    assert out.plan_status == 'planned' and policy.last_plan.iterations == 1


def test_a_tick_out_of_time_uses_the_previous_plan_and_says_so():
    sc = _transit(2, 2, 3)
    policy = sc.policy()
    xs, xd = np.array(sc.sheep), np.array(sc.dogs)
    first = policy(xs, xd)
    assert first.plan_status == 'planned'
    previous = policy.planner.previous.copy()
    policy.planner.settings = PredictiveSettings(budget=0.5)
    ticks = itertools.count()  # a clock that gains 1 s per reading
    policy.planner.clock = lambda: float(next(ticks))
    out = policy(xs, xd)
    assert out.plan_status == 'plan_timeout' and policy.last_plan.iterations == 0
    shifted = policy.planner.warm_start(xd, np.zeros_like(xd), policy.dt)
    a = policy.dt / PredictiveSettings().block_time
    np.testing.assert_allclose(policy.last_plan.u[0], (1 - a) * previous[0] + a * previous[1])
    assert np.isfinite(out.u).all() and shifted.shape == previous.shape


def test_the_cbf_filter_keeps_the_rows_whenever_they_are_feasible():
    """At the collision gain each tick reports (raised on most of these ticks)."""
    sc = _transit(4, 8, 1)
    policy = sc.policy()
    ctrl = policy.controller
    checked = raised = 0

    def record(xs, xd):
        nonlocal checked, raised
        out = policy(xs, xd)
        if out.status == 'solved' and out.max_slack == 0.0:
            A, b = ctrl.all_constraints(xs, xd, out.collision_gain)
            assert (A @ out.u.ravel() - b).max() <= 1e-5 * max(1.0, np.abs(b).max())
            checked += 1
            raised += out.collision_gain > ctrl.gamma
        return out

    record.controller = ctrl
    simulate(sc.with_(duration=1.0), record)
    assert checked > 10 and raised > 5


def _gain_controllers(rows, bodies, gammas=(5.0, 12.0)):
    walls = None if rows == 'per_sheep' else ArenaWalls((-3.0, 3.0, -3.0, 3.0))
    out = []
    for gamma in gammas:
        ctrl = HerdingController.of(
            MODEL,
            3,
            2,
            zones=[ProtectedZone((0.0, 0.0), 0.3)],
            collision=True,
            collision_form='distance',
            walls=walls,
            gamma=gamma,
            builder=rows,
        )
        ctrl.use([BodyRows(), CollisionGainWindow()] if bodies else [CollisionGainWindow()])
        if bodies:
            ctrl.find(BodyRows).place(np.full((3, 2), 0.03), np.full((2, 2), -0.04))
        out.append(ctrl)
    return out


def _in_window(ctrl, xs, xd, u_nominal, window=(5.0, 40.0)):
    """One solve with the gain window set for it, then none."""
    ctrl.find(CollisionGainWindow).window = window
    try:
        return ctrl.solve(xs, xd, u_nominal)
    finally:
        ctrl.find(CollisionGainWindow).window = None


@pytest.mark.parametrize('rows, bodies', [('graph', False), ('per_sheep', False), ('graph', True)])
def test_a_collision_gain_range_admits_the_nominal_approach_and_no_faster_one(rows, bodies):
    """A CollisionGainWindow (low, high): the collision rows (compiled, per sheep, or
    between bodies) get the least gain in the range that the nominal's approach needs,
    the walls keep gamma, and the command keeps the rows at the gain it reports."""
    base, built = _gain_controllers(rows, bodies)
    xs = np.array([[1.0, 0.0], [-1.5, 2.0], [2.0, -2.0]])
    xd = np.array([[0.2, 0.0], [-1.5, -1.0]])
    still = np.zeros((2, 2))
    assert _in_window(base, xs, xd, still).collision_gain == 5.0
    assert base.solve(xs, xd, still).collision_gain == 5.0
    sl = base.rows.slices['collision']
    seen = []
    for speed in (0.5, 2.0, 4.0, 6.0, 60.0):
        toward = np.array([[speed, 0.0], [0.0, 0.0]])  # dog 0 runs at sheep 0
        out = _in_window(base, xs, xd, toward)
        gain = out.collision_gain
        seen.append(gain)
        assert 5.0 <= gain <= 40.0
        (ref,) = _gain_controllers(rows, bodies, (gain,))
        A, b = ref.all_constraints(xs, xd)
        np.testing.assert_allclose(base.all_constraints(xs, xd, gain)[1][sl], b[sl], atol=1e-12)
        held = (A[sl] @ toward.ravel() - b[sl]).max() <= 1e-9
        assert held == (gain < 40.0), (speed, gain)  # admitted unless beyond the top
        if out.status == 'solved':
            assert (A[sl] @ out.u.ravel() - b[sl]).max() <= 1e-6
    assert seen == sorted(seen) and seen[-1] == 40.0 and any(5.0 < g < 40.0 for g in seen)
    # Only the collision rows move: the others (the walls) keep gamma, although a controller
    # built at another gamma moves them too; and the command keeps the walls at gamma.
    A0, b0 = base.all_constraints(xs, xd)
    rest = np.ones(len(b0), dtype=bool)
    rest[sl] = False
    np.testing.assert_allclose(base.all_constraints(xs, xd, 30.0)[1][rest], b0[rest], atol=1e-12)
    if 'walls' in base.rows.slices:
        assert not np.allclose(built.all_constraints(xs, xd)[1][rest], b0[rest])
        near = np.array([[0.2, 0.0], [-1.5, -2.7]])  # dog 1 near the wall y = -3
        into = np.array([[60.0, 0.0], [0.0, -60.0]])
        out = _in_window(base, xs, near, into)
        Aw, bw = base.all_constraints(xs, near)
        walls = base.rows.slices['walls']
        assert out.collision_gain == 40.0
        assert (Aw[walls] @ out.u.ravel() - bw[walls]).max() <= 1e-6
    assert base.solve(xs, xd, still).collision_gain == 5.0  # no range: gamma


def _gains_in_closed_loop(scenario, policy) -> list[float]:
    """The collision gain of every tick of a 1 s run that ``policy`` drives."""
    gains = []

    def record(xs, xd):
        out = policy(xs, xd)
        gains.append(out.collision_gain)
        return out

    record.controller = policy.controller
    simulate(scenario.with_(duration=1.0), record)
    return gains


def test_the_predictive_controller_reports_its_collision_gain_within_its_range():
    sc = _transit(2, 2, 7)
    policy = sc.policy()
    gains = _gains_in_closed_loop(sc, policy)
    top = policy.filter_gain_limit()
    assert min(gains) >= policy.controller.gamma and max(gains) <= top
    assert max(gains) > policy.controller.gamma  # the plan asked for a closer approach


def test_the_plan_predicts_the_sheep_as_the_simulator_moves_them():
    """The planner's coarse RK4 rollout (0.05 s steps) against the study's simulator
    (10 sub-steps per 20 ms tick) under the same constant dog velocities, for 1 s."""
    from herding_ros.sim.simulation import SheepIntegrator

    sc = _transit(4, 3, 5)
    planner = RecedingHorizonPlanner(4, 3, 2.0, collision_radius=sc.r_s)
    planner.set_model(sc.model)
    u = np.array([[0.5, -0.3], [-0.4, 0.2], [0.0, 0.6]])
    xs, ds, _ = planner.rollout(
        np.array(sc.sheep), np.array(sc.dogs), np.repeat(u[None], 10, axis=0), sensitivities=False
    )
    integ = SheepIntegrator(sc.model, 4, 3)
    x, d = np.array(sc.sheep), np.array(sc.dogs)
    for _ in range(50):
        x, d = integ.advance(x, d, u, 0.02, 10)
    assert np.abs(xs[-1] - x).max() < 0.01 and np.allclose(ds[-1], d)


def test_a_run_the_practical_controller_loses_and_the_predictive_one_wins():
    """Transit 6 sheep v 6 dogs, run 0 of seed 0, both at gamma 20 (so the predictive
    controller's gain range is [20, 20]): at an equal gain the practical controller is
    breached 2 cm deep at 0.36 s and the planned defence keeps every sheep out."""
    practical = _transit(6, 6, 0, 'practical', gamma=20.0, duration=4.0)
    predictive = practical.with_(controller='predictive')
    lost = simulate(practical, practical.policy())
    won = simulate(predictive, predictive.policy())
    assert not lost.metrics['success'] and lost.metrics['closest_zone_margin'] < -0.01
    assert won.metrics['success'] and not won.metrics['collided']


def test_the_filter_gain_stays_below_half_the_control_rate():
    sc = _transit(2, 2, 7)
    assert sc.policy().filter_gain_limit() == 20.0  # 50 Hz: the setting
    slow_sc = sc.with_(control_rate=20.0)
    slow = slow_sc.policy()
    assert slow.filter_gain_limit() == 10.0  # 20 Hz: g dt = 1/2
    assert max(_gains_in_closed_loop(slow_sc, slow)) <= 10.0 + 1e-12


def test_the_gain_the_plan_admits_wins_a_run_the_practical_controller_loses():
    """Transit 2 v 2, run 7 of seed 0 at the default gains: the practical controller's
    collision rows (gamma 5) make its dog give way and the flock breaches 4 cm deep; the
    predictive controller's plan admits a closer stand and holds, without a collision."""
    practical = _transit(2, 2, 7, 'practical', duration=3.0)
    predictive = practical.with_(controller='predictive')
    lost = simulate(practical, practical.policy())
    won = simulate(predictive, predictive.policy())
    assert not lost.metrics['success'] and lost.metrics['closest_zone_margin'] < -0.03
    assert won.metrics['success'] and not won.metrics['collided']


@pytest.mark.parametrize(
    'settings, match',
    [
        ({'blocks': 0}, 'blocks'),
        ({'budget': -1.0}, 'budget'),
        ({'target': float('nan')}, 'target'),
        ({'horizon': 2.0}, 'unknown predictive settings'),
        ({'iterations': 1.5}, 'iterations'),
        ({'collision_gain': 0.0}, 'collision_gain'),
        ({'collision_gain': True}, 'collision_gain'),
    ],
)
def test_bad_predictive_settings_are_refused_by_name(settings, match):
    with pytest.raises(ValueError, match=match):
        ControlSpec(controller='predictive', dog_max_speed=1.0, predictive=settings)


def test_predictive_needs_a_speed_cap_and_is_registered():
    assert 'predictive' in KINDS and KINDS['predictive'].can_adapt
    with pytest.raises(ValueError, match='dog_max_speed'):
        ControlSpec(controller='predictive')


def test_the_study_compares_predictive_and_refuses_bad_settings(tmp_path, capsys):
    out = tmp_path / 'study'
    base = [
        '--sheep',
        '2',
        '--dogs',
        '2',
        '--runs',
        '2',
        '--collision',
        'on',
        '--scenario',
        'transit',
        '--config',
        'experiments/speed_limited.yaml',
        '--no-progress',
        '--set',
        'duration=1.0',
    ]
    assert montecarlo(base + ['--controller', 'practical,predictive', '--out', str(out)]) == 0
    assert 'practical / predictive' in (out / 'tables.md').read_text()
    with pytest.raises(SystemExit) as exc:
        montecarlo(
            base
            + [
                '--controller',
                'predictive',
                '--set',
                'predictive.blocks=0',
                '--out',
                str(tmp_path / 'bad'),
            ]
        )
    assert exc.value.code == 2 and 'blocks' in capsys.readouterr().err


def test_adaptive_predictive_gives_the_planner_the_estimate():
    sc = _transit(2, 2, 1, adaptive=True, duration=0.5, k_g=1.5)  # truth: k_g 1.5
    belief = sc.with_(k_g=SheepModel().k_g)
    from herding_ros.control.registry import make_policy

    policy = make_policy(belief, belief.sheep, belief.dogs)
    simulate(sc, policy)
    assert isinstance(policy.inner, PredictivePolicy)
    planner_gains = policy.inner.planner.model.gain_vector()
    assert planner_gains[1] == pytest.approx(policy.controller.model.k_g)
    assert abs(policy.controller.model.k_g - 1.5) < abs(SheepModel().k_g - 1.5)


@pytest.mark.slow
def test_with_bodies_the_five_second_example_is_held_by_every_variant():
    """Arena 1 sheep v 2 dogs, seed-0 study run 6 (head start +1.05 s), dogs guarding the
    goal's zone.  Before robots had bodies the practical controller and the 1 s horizon
    were breached about 10 cm deep and only the arena family's 5 s horizon held it; with
    bodies (dogs kept apart, sheep robots that stop short of each other) all three hold
    it (docs/predictive.md), and none touches anything."""
    from herding_ros.study.tasks import Task, simulate_task

    config = load_config(None, ['practical.core_zone=goal'], family='arena')
    assert config['predictive']['block_time'] == 0.5
    seed = run_seed(0, 1, 2, 6)
    for name, sets in (('practical', {}), ('short', {'block_time': 0.1}), ('five', {})):
        cfg = {**config, 'predictive': {**config['predictive'], **sets}}
        kind = 'practical' if name == 'practical' else 'predictive'
        _, traj, _ = simulate_task(Task('arena', kind, 1, 2, True, 6, seed), cfg)
        assert traj.metrics['success'] and not traj.metrics['collided'], name
        assert traj.metrics['closest_zone_margin'] > 0.0, name
