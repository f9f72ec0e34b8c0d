"""The QP (dog_control / dog_control_with_col): feasible, min-norm, safe fallback, bad input."""

import numpy as np
import pytest
from helpers import brute_force_min_norm

from herding_ros import (
    CoincidentAgentsError,
    CustomBarrier,
    HerdingController,
    Pen,
    ProtectedZone,
    SheepModel,
)
from herding_ros.core.qp import BarrierQP
from herding_ros.core.row_modifiers import ZoneMargins

ZONE = [ProtectedZone((0.0, 0.0), 0.3)]


def _approaching_state(rng, n, m):
    """Sheep just outside the zone, heading in: the rows are active."""
    ang = rng.uniform(0, 2 * np.pi)
    centre = 0.45 * np.array([np.cos(ang), np.sin(ang)])
    xs = centre + rng.uniform(-0.08, 0.08, (n, 2))
    xs += (
        (0.32 - np.linalg.norm(xs, axis=1).clip(max=0.32))[:, None]
        * xs
        / np.linalg.norm(xs, axis=1)[:, None]
    )
    xd = rng.uniform(-1.5, 1.5, (m, 2))
    xd[np.linalg.norm(xd - centre, axis=1) < 0.4] += 1.0
    return xs, xd


@pytest.mark.parametrize(
    'n,m,collision', [(1, 1, False), (2, 1, False), (2, 2, True), (3, 2, False)]
)
@pytest.mark.parametrize('seed', range(4))
def test_solution_is_feasible_and_min_norm(n, m, collision, seed):
    rng = np.random.default_rng(seed)
    ctrl = HerdingController.of(SheepModel(), n, m, zones=ZONE, collision=collision, compile=False)
    xs, xd = _approaching_state(rng, n, m)
    A, b = ctrl.constraints(xs, xd)
    res = ctrl.solve(xs, xd)
    reference = brute_force_min_norm(A, b)
    if reference is None:  # no active set solves it: expect the documented fallback
        assert not res.ok and res.fallback and np.all(res.u == 0)
        return
    assert res.ok, res.status
    u = res.u.ravel()
    scale = np.linalg.norm(A, axis=1)
    assert np.all((A @ u - b) / scale <= 1e-5)
    assert np.linalg.norm(u) == pytest.approx(np.linalg.norm(reference), rel=1e-4, abs=1e-7)


def test_inactive_rows_skip_the_solver_and_return_zero():
    ctrl = HerdingController.of(SheepModel(goal=(3.0, 3.0)), 2, 1, zones=ZONE, compile=False)
    res = ctrl.solve([[1.0, 1.0], [1.2, 1.1]], [[-1.0, -1.0]])
    assert res.ok and not res.solver_called and np.all(res.u == 0)


def test_infeasible_problem_gives_zero_fallback_and_status():
    never = CustomBarrier(lambda xs, xd: -10.0 - xs[:, 0])
    # k_D = 0: sheep ignore dogs, so the row is 0 u <= b with b < 0.
    ctrl = HerdingController.of(SheepModel(k_d=0.0), 1, 1, barriers=[never], compile=False)
    res = ctrl.solve([[1.0, 0.0]], [[-1.0, 0.0]])
    assert not res.ok and res.fallback and res.status != 'solved'
    assert np.all(res.u == 0) and np.all(np.isfinite(res.u))


def test_qp_detects_contradictory_rows():
    qp = BarrierQP(2, np.array([False, False]))
    out = qp.solve(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))
    assert out.status != 'solved'


def test_slack_relaxes_soft_rows_only():
    qp = BarrierQP(2, np.array([True, False]), slack_penalty=1e3)
    A = np.array([[1.0, 0.0], [-1.0, 0.0]])
    out = qp.solve(A, np.array([-1.0, -1.0]))  # x <= -1 (soft) and x >= 1 (hard)
    assert out.status == 'solved'
    assert out.u[0] == pytest.approx(1.0, abs=1e-5) and out.slack[0] == pytest.approx(2.0, abs=1e-4)


def test_box_limits_and_nominal_velocity():
    qp = BarrierQP(2, np.array([False]), u_max=0.5)
    out = qp.solve(np.array([[1.0, 1.0]]), np.array([0.2]), u_nom=np.array([1.0, -2.0]))
    assert out.status == 'solved'
    assert np.all(np.abs(out.u) <= 0.5 + 1e-7) and out.u.sum() <= 0.2 + 1e-6
    np.testing.assert_allclose(out.u, [0.5, -0.5], atol=1e-5)


def test_warm_started_ticks_agree_with_fresh_solves():
    rng = np.random.default_rng(5)
    ctrl = HerdingController.of(SheepModel(), 3, 2, zones=ZONE, collision=True, compile=False)
    for _ in range(20):
        xs, xd = _approaching_state(rng, 3, 2)
        fresh = HerdingController.of(SheepModel(), 3, 2, zones=ZONE, collision=True, compile=False)
        a, b = ctrl.solve(xs, xd), fresh.solve(xs, xd)
        assert a.status == b.status
        np.testing.assert_allclose(a.u, b.u, atol=1e-5)


@pytest.mark.parametrize(
    'xs,xd,match',
    [
        ([[1.0, 0]], [[0, 1.0]], 'sheep_xy must have shape'),
        ([[1.0, 0], [np.nan, 0]], [[0, 1.0]], 'not finite'),
        ([[1.0, 0], [2, 0]], [[0, np.inf]], 'not finite'),
        ([[1.0, 0], [2, 0]], [[0, 1.0], [1, 1]], 'dog_xy must have shape'),
    ],
)
def test_bad_positions_raise_named_errors(xs, xd, match):
    ctrl = HerdingController.of(SheepModel(), 2, 1, zones=ZONE, collision=True, compile=False)
    with pytest.raises(ValueError, match=match):
        ctrl.solve(xs, xd)


def test_coincident_dog_and_sheep_raise():
    ctrl = HerdingController.of(SheepModel(), 2, 1, zones=ZONE, collision=True, compile=False)
    with pytest.raises(CoincidentAgentsError, match='coincide'):
        ctrl.constraints([[1.0, 0], [2, 0]], [[1.0, 0]])


@pytest.mark.parametrize(
    'kwargs,match',
    [
        ({'p1': 0}, 'p1'),
        ({'p2': -1}, 'p2'),
        ({'gamma': 0}, 'gamma'),
        ({'n_sheep': 0}, 'n_sheep'),
        ({'n_dogs': 1.5}, 'n_dogs'),
        ({'velocity_box': -1}, 'velocity_box'),
        ({'dog_max_speed': -1}, 'dog_max_speed'),
        ({'collision': True, 'collision_radius': -0.1}, 'collision radius'),
        ({'dog_separation': 0}, 'separation'),
    ],
)
def test_bad_parameters_raise_named_errors(kwargs, match):
    args = dict(n_sheep=2, n_dogs=2, zones=ZONE, compile=False)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        HerdingController.of(SheepModel(), **args)


@pytest.mark.parametrize(
    'center,radius,match',
    [
        ((0, 0), -0.3, 'radius'),
        ((0, 0), 0, 'radius'),
        ((np.nan, 0), 0.3, 'center'),
        ((1,), 0.3, 'center'),
    ],
)
def test_bad_zones_raise(center, radius, match):
    with pytest.raises(ValueError, match=match):
        ProtectedZone(center, radius)


def test_set_gains_changes_rows_without_rebuild():
    ctrl = HerdingController.of(SheepModel(), 1, 1, zones=ZONE, p1=1.0, p2=1.0, compile=False)
    xs, xd = [[1.0, 0.2]], [[1.5, 0.0]]
    b1 = ctrl.constraints(xs, xd)[1]
    fn = ctrl.buffers.builder._tick
    ctrl.set_gains(p1=2.0, p2=3.0)
    b2 = ctrl.constraints(xs, xd)[1]
    assert ctrl.buffers.builder._tick is fn and not np.allclose(b1, b2)
    with pytest.raises(ValueError, match='p2'):
        ctrl.set_gains(p2=float('nan'))


@pytest.mark.parametrize('seed', range(25))
@pytest.mark.parametrize('active_set_steps,screen', [(0, True), (0, False), (6, True)])
def test_certified_shortcut_and_proxsuite_agree_with_brute_force(
    seed, active_set_steps, screen, monkeypatch
):
    """Random small QPs: the KKT-certified active-set path and ProxSuite give the optimum."""
    import herding_ros.core.qp as qp_module

    monkeypatch.setattr(qp_module, 'ACTIVE_SET_STEPS', active_set_steps)
    rng = np.random.default_rng(seed)
    n_u, rows = 4, 7
    A = rng.normal(size=(rows, n_u))
    b = rng.normal(size=rows)
    u_nom = rng.normal(size=n_u) if seed % 2 else None
    qp = BarrierQP(n_u, np.zeros(rows, dtype=bool), screen=screen)
    for _ in range(2):  # second call exercises warm state
        out = qp.solve(A, b, u_nom)
        ref = brute_force_min_norm(A, b, u_nom)
        if ref is None:
            assert out.status != 'solved'
            continue
        assert out.status == 'solved'
        np.testing.assert_allclose(out.u, ref, atol=1e-5)
        if active_set_steps == 0 and np.any(A @ (np.zeros(n_u) if u_nom is None else u_nom) > b):
            assert out.solver_called


@pytest.mark.parametrize('seed', range(8))
@pytest.mark.parametrize('options', [{}, dict(slack_penalty=1e3, u_max=2.0)])
@pytest.mark.parametrize('max_rounds,max_set', [(1, 512), (1, 256), (12, 256)])
def test_constraint_generation_is_exact(seed, options, max_rounds, max_set, monkeypatch):
    """Hundreds of candidate rows: the working-set rounds give the all-rows optimum."""
    import herding_ros.core.qp as qp_module

    monkeypatch.setattr(qp_module, 'MAX_ROUNDS', max_rounds)
    monkeypatch.setattr(qp_module, 'MAX_WORKING_SET', max_set)
    rng = np.random.default_rng(100 + seed)
    n_u, rows = 8, 400
    soft = rng.uniform(size=rows) < 0.3
    A = rng.normal(size=(rows, n_u)) * rng.uniform(0.1, 10.0, (rows, 1))
    b = rng.uniform(-1.0, 0.5, rows) * np.linalg.norm(A, axis=1)  # many violated at u = 0
    # Feasible: every hard row (every row without slack) holds near a point inside the box.
    u_feas = rng.uniform(-1.0, 1.0, n_u)
    hard = ~soft if options else np.ones(rows, dtype=bool)
    b[hard] = np.maximum(b, A @ u_feas + 0.3 * np.linalg.norm(A, axis=1))[hard]
    gen, full = BarrierQP(n_u, soft, **options), BarrierQP(n_u, soft, screen=False, **options)
    runs, subsets = [], []

    def recording_run(rows_, keep, u):
        out = original(rows_, keep, u)
        runs.append(keep.size)
        subsets.append((keep.tolist(), rows_.excess(keep, out[1][:n_u])))
        return out

    original = gen._run
    monkeypatch.setattr(gen, '_run', recording_run)
    a, f = gen.solve(A, b), full.solve(A, b)
    assert a.status == f.status == 'solved'
    np.testing.assert_allclose(a.u, f.u, atol=1e-5)
    np.testing.assert_allclose(a.slack, f.slack, atol=1e-5)  # per soft row, same order
    assert np.all((A @ a.u - b)[hard] <= 1e-6 * np.linalg.norm(A, axis=1)[hard])
    assert runs[0] < rows  # the first round saw a working set only
    if max_rounds == 1 and len(runs) > 1 and max_set >= rows:
        assert runs[-1] == rows  # out of rounds: the whole set, at once
    if max_rounds == 1 and max_set < rows:
        # Out of rounds and too many rows for one solve: the set only grows until it settles.
        assert runs[-1] < rows
        for (before, _), (after, _) in zip(subsets, subsets[1:]):
            assert set(before) <= set(after)
    if max_rounds > 1:
        assert runs[-1] < rows  # settled on a working set
        # A round keeps only the rows the previous answer holds (nearly) active.
        for (before, excess), (after, _) in zip(subsets, subsets[1:]):
            kept = np.isin(before, after)
            assert np.all(excess[~kept] < -1e-7)


@pytest.mark.parametrize('seed', range(10))
def test_row_screening_is_exact_with_slack_box_and_nominal(seed):
    """Dropping rows that cannot be active never changes the answer (sequences of ticks)."""
    rng = np.random.default_rng(seed)
    n_u, rows = 4, 30
    soft = rng.uniform(size=rows) < 0.4
    args = dict(slack_penalty=1e3, u_max=1.5)
    screened, full = BarrierQP(n_u, soft, **args), BarrierQP(n_u, soft, screen=False, **args)
    A = rng.normal(size=(rows, n_u))
    b = np.where(soft, rng.uniform(-1.0, 1.0, rows), rng.uniform(0.5, 3.0, rows))
    solved = 0
    for _ in range(15):  # slowly drifting rows, like ticks
        A += 0.05 * rng.normal(size=A.shape)
        b += 0.02 * rng.normal(size=b.shape)
        u_nom = rng.normal(size=n_u)
        a, f = screened.solve(A, b, u_nom), full.solve(A, b, u_nom)
        assert a.status == f.status
        if a.status == 'solved':
            solved += 1
            np.testing.assert_allclose(a.u, f.u, atol=1e-5)
            assert np.all(np.abs(a.u) <= 1.5 + 1e-7)
    assert solved >= 10


@pytest.mark.parametrize('angle', np.linspace(0.0, 2 * np.pi, 17)[:-1])
def test_speed_limit_octagon_keeps_speed_in_every_direction(angle):
    """A far-away nominal in any direction: |u| <= limit, and at least 92 % of it is usable."""
    ctrl = HerdingController.of(
        SheepModel(),
        1,
        2,
        zones=[ProtectedZone((5.0, 5.0), 0.3)],
        dog_max_speed=2.0,
        collision=False,
        compile=False,
    )
    want = 10.0 * np.array([np.cos(angle), np.sin(angle)])
    res = ctrl.solve([[-3.0, -3.0]], [[0.0, 0.0], [1.0, 1.0]], u_nominal=[want, -want])
    assert res.ok
    speeds = np.linalg.norm(res.u, axis=1)
    assert np.all(speeds <= 2.0 + 1e-6)
    assert np.all(speeds >= 0.92 * 2.0)
    # The constraint rows stay out of constraints(): the paper's rows only.
    assert ctrl.constraints([[-3.0, -3.0]], [[0.0, 0.0], [1.0, 1.0]])[0].shape[0] == 1


def test_bad_speed_limit_and_collision_form_raise():
    with pytest.raises(ValueError, match='dog_max_speed'):
        HerdingController.of(SheepModel(), 1, 1, zones=ZONE, dog_max_speed=-1.0, compile=False)
    with pytest.raises(ValueError, match='collision form'):
        HerdingController.of(
            SheepModel(), 1, 1, zones=ZONE, collision=True, collision_form='cubic', compile=False
        )


def test_set_zones_moves_the_rows_like_a_fresh_controller():
    rng = np.random.default_rng(5)
    xs, xd = rng.uniform(-1, 1, (3, 2)), rng.uniform(-1, 1, (2, 2))
    kw = dict(collision=True, compile=False)
    a = [ProtectedZone((0.5, 0.1), 0.3), ProtectedZone((-0.4, 0.2), 0.25)]
    b = [ProtectedZone((-0.7, 0.6), 0.2), ProtectedZone((0.3, -0.9), 0.35)]
    for rows in ('graph', 'per_sheep'):
        moved = HerdingController.of(SheepModel(), 3, 2, zones=a, builder=rows, **kw)
        moved.set_zones(b)
        fresh = HerdingController.of(SheepModel(), 3, 2, zones=b, builder=rows, **kw)
        for got, want in zip(moved.all_constraints(xs, xd), fresh.all_constraints(xs, xd)):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match='built for 2 zones'):
        moved.set_zones(b[:1])


def test_study_reuses_controllers_across_zone_layouts_exactly():
    """A Monte Carlo worker reuses one controller per size; runs must equal a fresh replay."""
    from herding_ros.sim.simulation import simulate
    from herding_ros.study.config import load_config
    from herding_ros.study.families import random_scenario, run_seed
    from herding_ros.study.tasks import Task, simulate_task

    cfg = load_config()
    cfg.update(duration=1.0, dog_max_speed=2.0)
    for run in range(3):  # zones move from run to run
        seed = run_seed(11, 2, 2, run)
        for ctrl in ('paper', 'practical'):
            task = Task('two-zones', ctrl, 2, 2, True, run, seed)
            _, reused, _ = simulate_task(task, cfg)
            sc = random_scenario('two-zones', 2, 2, seed, cfg, controller=ctrl, collision=True)
            fresh = simulate(sc, sc.policy())
            np.testing.assert_allclose(reused.sheep, fresh.sheep, atol=1e-9)


@pytest.mark.parametrize('k', [1, 2, 3, 4, 6])
def test_small_gram_solves_match_numpy_and_refuse_singular_sets(k):
    """The closed forms of the active-set steps agree with numpy; dependent rows give None."""
    from herding_ros.core.qp import _small_solve

    rng = np.random.default_rng(k)
    for _ in range(50):
        rows = rng.normal(size=(k, 8)) * rng.uniform(1e-3, 1e3, (k, 1))
        rhs = rng.normal(size=k)
        gram = rows @ rows.T
        np.testing.assert_allclose(
            _small_solve(gram, rhs), np.linalg.solve(gram, rhs), rtol=1e-6, atol=1e-12
        )
    if 1 < k <= 3:  # the closed forms check the determinant
        rows = rng.normal(size=(k, 8))
        rows[-1] = 2.0 * rows[0]
        assert _small_solve(rows @ rows.T, np.ones(k)) is None


@pytest.mark.parametrize('rows', ['graph', 'per_sheep'])
@pytest.mark.parametrize('pens,collision', [((), True), ((), False), (('pen',), True)])
def test_reported_barrier_minima_are_those_of_the_rows(rows, pens, collision):
    """min_barrier / min_collision_barrier (computed in C on the graph path) equal min h."""
    from herding_ros import Pen

    rng = np.random.default_rng(7)
    pen = [Pen((0.0, 0.0), 2.0)] if pens else []
    ctrl = HerdingController.of(
        SheepModel(), 4, 3, zones=ZONE, pens=pen, collision=collision, compile=False, builder=rows
    )
    for _ in range(3):
        xs, xd = _approaching_state(rng, 4, 3)
        h, _, _ = ctrl.barrier_values(xs, xd)
        res = ctrl.solve(xs, xd)
        assert res.min_barrier == pytest.approx(h[ctrl.rows.soft].min(), rel=1e-12)
        if collision:
            assert res.min_collision_barrier == pytest.approx(
                h[ctrl.rows.slices['collision']].min(), rel=1e-12
            )
        else:
            assert res.min_collision_barrier == np.inf


@pytest.mark.parametrize('seed', range(8))
def test_every_row_soft_keeps_the_qp_small_and_exact(seed):
    """The relaxed QP's shape (every row soft, per-row prices): slacks live in the row slots.

    One slack variable per row made a 100 x 20 relaxed solve a 2,200-variable dense QP
    (~10 s); per slot, the solver sees n_u + capacity variables, and the answer and the
    per-row slacks equal the all-rows QP's.
    """
    rng = np.random.default_rng(300 + seed)
    n_u, rows = 6, 400
    soft = np.ones(rows, dtype=bool)
    prices = rng.choice([1e3, 1e5], rows)
    A = rng.normal(size=(rows, n_u))
    b = rng.uniform(-0.2, 3.0, rows)  # a few dozen rows violated at u = 0
    gen = BarrierQP(n_u, soft, slack_penalty=prices, u_max=2.0)
    full = BarrierQP(n_u, soft, slack_penalty=prices, u_max=2.0, screen=False)
    a, f = gen.solve(A, b), full.solve(A, b)
    assert a.status == f.status == 'solved'
    np.testing.assert_allclose(a.u, f.u, atol=1e-5)
    np.testing.assert_allclose(a.slack, f.slack, atol=1e-5)
    assert a.slack.shape == (rows,) and a.slack.min() >= -1e-6, a.slack.min()
    # A row's violation (rows are solved at unit norm: in m/s) is its slack at the optimum.
    viol = np.maximum((A @ a.u - b) / np.linalg.norm(A, axis=1), 0.0)
    np.testing.assert_allclose(viol, np.maximum(a.slack, 0.0), atol=1e-5)
    assert gen._objects and all(obj.n == n_u + obj.cap for obj in gen._objects.values())
    assert max(gen._objects) < rows  # settled on a working set


def test_soft_rows_need_a_positive_price():
    with pytest.raises(ValueError, match='slack_penalty must be > 0'):
        BarrierQP(2, np.array([True, True]), slack_penalty=np.array([1.0, 0.0]))


def test_generation_gives_up_past_the_working_set_limit(monkeypatch):
    """Soft rows that all end up slack-positive: past MAX_WORKING_SET the tick is unsolved.

    The alternative, one dense solve with every row and its slack, took 160 s at 2,100 rows.
    The controller then reports it (not ok) and falls back to a finite command.
    """
    import herding_ros.core.qp as qp_module

    monkeypatch.setattr(qp_module, 'MAX_WORKING_SET', 64)
    rng = np.random.default_rng(5)
    n_u, rows = 6, 400
    A = rng.normal(size=(rows, n_u))
    b = -rng.uniform(0.5, 1.0, rows)  # every row violated, none can be met
    qp = BarrierQP(n_u, np.ones(rows, dtype=bool), slack_penalty=1e3, u_max=2.0)
    out = qp.solve(A, b)
    assert out.status == 'max_rounds' and np.all(np.isfinite(out.u))
    assert max(qp._objects) <= 64


def test_a_planted_library_in_the_cache_is_never_loaded(tmp_path, monkeypatch):
    """A library under the expected name (or a symlink to one) that this package did not
    build is rebuilt, not loaded: its constructor would run inside the node."""
    import hashlib
    import os
    import subprocess

    import casadi as ca

    from herding_ros.core import codegen

    if codegen.compiler() is None:
        pytest.fail('this test needs a C compiler (gcc)')
    cache = tmp_path / 'cache'
    monkeypatch.setenv('HERDING_ROS_CACHE', str(cache))
    x = ca.SX.sym('x')
    fn = ca.Function('planted_twin', [x], [2 * x])
    # The name compile_function will look for.
    src = tmp_path / 'gen'
    src.mkdir()
    cwd = os.getcwd()
    os.chdir(src)
    fn.generate('planted_twin.c', {'with_header': False})
    os.chdir(cwd)
    key = hashlib.sha256(
        (src / 'planted_twin.c').read_bytes() + b'-O2' + ca.__version__.encode()
    ).hexdigest()
    cache.mkdir(mode=0o700)
    target = cache / f'planted_twin_{key[:24]}.so'
    marker = tmp_path / 'pwned'
    evil = tmp_path / 'evil.c'
    evil.write_text(
        '#include <stdio.h>\n__attribute__((constructor)) static void f(void)'
        f'{{ FILE *h = fopen("{marker}", "w"); if (h) fclose(h); }}\n'
        + (src / 'planted_twin.c').read_text()
    )
    for planted in ('file', 'symlink'):
        lib = tmp_path / f'evil_{planted}.so'
        subprocess.run(
            [codegen.compiler(), '-shared', '-fPIC', '-o', str(lib), str(evil), '-lm'], check=True
        )
        target.unlink(missing_ok=True)
        target.with_suffix(codegen.RECORD).unlink(missing_ok=True)
        if planted == 'file':
            os.replace(lib, target)
        else:
            target.symlink_to(lib)
        compiled = codegen.compile_function(fn)
        assert float(compiled(3.0)) == 6.0
        assert not marker.exists(), f'a planted {planted} was loaded'
        assert codegen.trusted(target) and not target.is_symlink()
    # A cache folder others may write to is not used at all.
    cache.chmod(0o777)
    codegen._PRIVATE_FALLBACK.clear()
    assert codegen.private_cache_dir() != cache
    codegen._PRIVATE_FALLBACK.clear()


@pytest.mark.parametrize('rows', ['graph', 'per_sheep'])
def test_a_sheeps_zone_margin_gives_its_rows_the_grown_disc_and_leaves_the_others(rows):
    """Sheep i's zone row with margin e is the row of the disc of radius R + e (a pen's:
    R - e); the other sheep's rows, the collision rows and h itself stay as they were."""
    sheep = np.array([[1.0, 0.2], [0.9, -0.4], [-0.8, 0.7]])
    dogs = np.array([[0.4, 0.5], [-0.3, -0.6]])
    zones, pens = (
        [ProtectedZone((0.0, 0.0), 0.3), ProtectedZone((2.0, 2.0), 0.5)],
        [Pen((0.0, 0.5), 3.0)],
    )
    ctrl = HerdingController.of(
        SheepModel(), 3, 2, zones=zones, pens=pens, collision=True, compile=False, builder=rows
    )
    A0, b0 = ctrl.all_constraints(sheep, dogs)
    h0 = ctrl.barrier_values(sheep, dogs)[0]
    eps = np.array([[0.0, 0.1, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.2]])
    margins = ZoneMargins()
    ctrl.use([margins])
    margins.update(eps)
    A, b = ctrl.all_constraints(sheep, dogs)
    assert np.array_equal(A, A0) and np.array_equal(ctrl.barrier_values(sheep, dogs)[0], h0)
    grown = [
        [ProtectedZone(z.center, z.radius + e) for z, e in zip(zones, eps[:2, i])] for i in range(3)
    ]
    for i in range(3):
        ref = HerdingController.of(
            SheepModel(),
            3,
            2,
            zones=grown[i],
            pens=[Pen(pens[0].center, pens[0].radius - eps[2, i])],
            collision=True,
            compile=False,
            builder=rows,
        )
        ref.set_gains(p1=ctrl.p1, p2=ctrl.p2)
        b_ref = ref.all_constraints(sheep, dogs)[1]
        for label in ('zone0', 'zone1', 'pen0'):
            row = ctrl.rows.slices[label].start + i
            assert b[row] == pytest.approx(b_ref[row], abs=1e-12)
    changed = np.flatnonzero(np.abs(b - b0) > 0)
    starts = ctrl.rows.slices
    assert sorted(changed) == sorted(
        [starts['zone0'].start + 1, starts['zone1'].start, starts['pen0'].start + 2]
    )
    margins.update(None)
    assert np.array_equal(ctrl.all_constraints(sheep, dogs)[1], b0)


def test_bad_zone_margins_are_refused_by_name():
    ctrl = HerdingController.of(
        SheepModel(), 2, 1, zones=ZONE, pens=[Pen((0.0, 0.0), 2.0)], compile=False
    )
    margins = ZoneMargins()
    ctrl.use([margins])
    for bad in (np.zeros(2), np.full((2, 2), np.nan), -np.ones((2, 2))):
        with pytest.raises(ValueError, match='zone margins must be a .discs, sheep. array'):
            margins.update(bad)
    xs, xd = [[1.0, 0.2], [1.2, 0.0]], [[1.5, 0.0]]
    margins.update(np.zeros((1, 2)))  # one disc short: refused where the rows are known
    with pytest.raises(ValueError, match='zone margins must be 2 x 2'):
        ctrl.solve(xs, xd)
    margins.update(np.array([[0.0, 0.0], [0.0, 2.0]]))
    with pytest.raises(ValueError, match='a margin of a pen reaches its radius 2 m'):
        ctrl.solve(xs, xd)
