"""Every barrier row checked against finite differences of h along simulated motion."""

import casadi as ca
import numpy as np
import pytest
from helpers import barrier_derivatives_fd

from herding_ros import CustomBarrier, HerdingController, Pen, ProtectedZone, SheepModel

CASES = [(1, 1, 1, False, None), (2, 3, 1, True, None), (4, 2, 2, True, 0.2), (5, 4, 3, True, 0.1)]


def _random_state(rng, n, m):
    return rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-1.5, 1.5, (m, 2))


@pytest.mark.parametrize('n,m,n_zones,collision,separation', CASES)
@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('form', ['squared', 'distance'])
def test_rows_match_finite_differences(n, m, n_zones, collision, separation, seed, form):
    rng = np.random.default_rng(seed + 100 * n + 10 * m)
    model = SheepModel(k_s=0.3, k_g=1.0, k_d=0.08, r_s=0.15, goal=tuple(rng.uniform(-1, 1, 2)))
    zones = [
        ProtectedZone(tuple(rng.uniform(-1, 1, 2)), rng.uniform(0.1, 0.4)) for _ in range(n_zones)
    ]
    pens = [Pen((0.1, 0.0), 2.5)]
    custom = [CustomBarrier(lambda xs, xd: 2.0 - xs[:, 0] - 0.5 * xs[:, 1] ** 2)]
    ctrl = HerdingController.of(
        model,
        n,
        m,
        zones=zones,
        pens=pens,
        barriers=custom,
        p1=rng.uniform(0.5, 3),
        p2=rng.uniform(0.5, 3),
        gamma=rng.uniform(0.5, 3),
        collision=collision,
        collision_form=form,
        dog_separation=separation,
        compile=False,
    )
    xs, xd = _random_state(rng, n, m)
    u = rng.normal(size=(m, 2))
    A, b = ctrl.all_constraints(xs, xd)
    h, hd, hdd = barrier_derivatives_fd(ctrl, xs, xd, u)
    alpha, beta = ctrl.p1 + ctrl.p2, ctrl.p1 * ctrl.p2
    expected = np.where(ctrl.rows.degree == 2, hdd + alpha * hd + beta * h, hd + ctrl.gamma * h)
    got = 2.0 * (b - A @ u.ravel())  # rows are halved, as the paper prints them
    np.testing.assert_allclose(got, expected, rtol=2e-4, atol=2e-4 * (1 + np.abs(expected).max()))


@pytest.mark.parametrize('n,m,n_zones,collision,separation', CASES[1:])
@pytest.mark.parametrize('seed', [0, 1])
def test_capped_model_rows_match_finite_differences_of_capped_sheep(
    n, m, n_zones, collision, separation, seed
):
    """With ``capped_model`` the rows are those of sheep saturating at sheep_max_speed:
    checked against finite differences of capped motion, in states where some sheep
    run at the cap and others do not (the cap sits between their model speeds)."""
    rng = np.random.default_rng(seed + 100 * n + 10 * m)
    model = SheepModel(k_s=0.3, k_g=1.0, k_d=0.08, r_s=0.15, goal=(3.0, 0.5))
    zones = [
        ProtectedZone(tuple(rng.uniform(-1, 1, 2)), rng.uniform(0.1, 0.4)) for _ in range(n_zones)
    ]
    ctrl = HerdingController.of(
        model,
        n,
        m,
        zones=zones,
        pens=[Pen((0.1, 0.0), 3.5)],
        p1=rng.uniform(0.5, 3),
        p2=rng.uniform(0.5, 3),
        gamma=rng.uniform(0.5, 3),
        collision=collision,
        collision_form='distance',
        dog_separation=separation,
        capped_model=True,
        compile=False,
    )
    xs, xd = _random_state(rng, n, m)
    speeds = np.linalg.norm(model.velocity(xs, xd), axis=1)
    ordered = np.sort(speeds)  # a cap between two sheep's speeds: off the kink
    cap = 0.5 * float(ordered[n // 2 - 1] + ordered[n // 2])
    ctrl.sheep_max_speed = cap
    assert (speeds > cap).any()
    u = rng.normal(size=(m, 2))
    A, b = ctrl.all_constraints(xs, xd)
    h, hd, hdd = barrier_derivatives_fd(ctrl, xs, xd, u, sheep_max_speed=cap)
    alpha, beta = ctrl.p1 + ctrl.p2, ctrl.p1 * ctrl.p2
    expected = np.where(ctrl.rows.degree == 2, hdd + alpha * hd + beta * h, hd + ctrl.gamma * h)
    got = 2.0 * (b - A @ u.ravel())
    np.testing.assert_allclose(got, expected, rtol=2e-4, atol=2e-4 * (1 + np.abs(expected).max()))
    # ... and they are not the unbounded model's rows, which this state tells apart.
    plain = HerdingController.of(
        model,
        n,
        m,
        zones=zones,
        pens=[Pen((0.1, 0.0), 3.5)],
        p1=ctrl.p1,
        p2=ctrl.p2,
        gamma=ctrl.gamma,
        collision=collision,
        collision_form='distance',
        dog_separation=separation,
        compile=False,
    )
    A0, b0 = plain.all_constraints(xs, xd)
    assert np.abs(b0 - b).max() > 1e-3
    # No cap (None) is the unbounded model, to round-off.
    ctrl.sheep_max_speed = None
    A1, b1 = ctrl.all_constraints(xs, xd)
    np.testing.assert_allclose(A1, A0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b1, b0, rtol=1e-12, atol=1e-12)


def test_capped_model_needs_the_single_graph():
    with pytest.raises(ValueError, match='capped model'):
        HerdingController.of(
            SheepModel(),
            3,
            2,
            zones=[ProtectedZone((0, 0), 0.3)],
            capped_model=True,
            builder='per_sheep',
            compile=False,
        )
    with pytest.raises(ValueError, match='sheep_max_speed'):
        HerdingController.of(
            SheepModel(), 3, 2, zones=[ProtectedZone((0, 0), 0.3)], capped_model=True, compile=False
        ).sheep_max_speed = -1.0


def test_paper_rows_closed_form_herdingcon1_and_collisioncon1():
    """constraints() reproduces the printed A^H_i, b^H_i and A^C_i, b^C_i for n = 2, m = 2."""
    rng = np.random.default_rng(7)
    model = SheepModel(goal=(0.0, 0.0))
    zone = ProtectedZone((0.1, -0.2), 0.3)
    ctrl = HerdingController.of(
        model, 2, 2, zones=[zone], p1=2.0, p2=3.0, gamma=1.5, collision=True, compile=False
    )
    xs, xd = rng.uniform(-1.5, 1.5, (2, 2)), rng.uniform(-1.5, 1.5, (2, 2))
    A, b = ctrl.constraints(xs, xd)
    assert A.shape == (2 + 4, 4)
    sx_s, sx_d = ca.SX.sym('s', 2, 2), ca.SX.sym('d', 2, 2)
    f_sym = model.symbolic_velocity(sx_s, sx_d)
    J = ca.Function(
        'J',
        [sx_s, sx_d],
        [
            ca.jacobian(ca.vec(f_sym.T), ca.vec(sx_s.T)),
            ca.jacobian(ca.vec(f_sym.T), ca.vec(sx_d.T)),
        ],
    )
    JS, JD = (np.array(x) for x in J(xs, xd))
    f = model.velocity(xs, xd)
    xp = np.array(zone.center)
    alpha, beta = 5.0, 6.0
    for i in range(2):
        r = xs[i] - xp
        h = r @ r - zone.radius**2
        A_i = -r @ JD[2 * i : 2 * i + 2, :]
        b_i = (
            f[i] @ f[i]
            + r @ (JS[2 * i : 2 * i + 2, :] @ f.ravel())
            + alpha * r @ f[i]
            + beta * h / 2
        )
        np.testing.assert_allclose(A[i], A_i, rtol=1e-10, atol=1e-12)
        assert b[i] == pytest.approx(b_i, rel=1e-10)
    for i in range(2):
        for k in range(2):
            row = 2 + i * 2 + k
            d = xs[i] - xd[k]
            expect = np.zeros(4)
            expect[2 * k : 2 * k + 2] = d
            np.testing.assert_allclose(A[row], expect, atol=1e-12)
            assert b[row] == pytest.approx(1.5 / 2 * (d @ d - 0.15**2) + d @ f[i], rel=1e-10)


def test_constraints_exclude_dog_dog_rows():
    ctrl = HerdingController.of(
        SheepModel(),
        3,
        3,
        zones=[ProtectedZone((0, 0), 0.3)],
        collision=True,
        dog_separation=0.2,
        compile=False,
    )
    xs = np.array([[1.0, 0], [1.2, 0.3], [1.1, -0.3]])
    xd = np.array([[-1.0, 0], [0, 1.0], [0.5, -1.0]])
    assert ctrl.constraints(xs, xd)[0].shape == (3 + 9, 6)
    assert ctrl.all_constraints(xs, xd)[0].shape == (3 + 9 + 3, 6)


def test_compiled_and_virtual_machine_rows_agree():
    pytest.importorskip('shutil').which('gcc') or pytest.skip('no C compiler on this machine')
    kw = dict(zones=[ProtectedZone((0, 0), 0.3)], collision=True)
    vm = HerdingController.of(SheepModel(), 4, 3, compile=False, **kw)
    cc = HerdingController.of(SheepModel(), 4, 3, compile=True, **kw)
    assert cc.compiled and not vm.compiled
    rng = np.random.default_rng(3)
    xs, xd = rng.uniform(-2, 2, (4, 2)), rng.uniform(-2, 2, (3, 2))
    for a, c in zip(vm.constraints(xs, xd), cc.constraints(xs, xd)):
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    'n,m,n_zones,n_pens,collision,separation',
    [
        (1, 1, 1, 0, True, False),
        (3, 2, 2, 1, True, True),
        (6, 3, 1, 1, False, True),
        (5, 4, 0, 1, True, False),
    ],
)
@pytest.mark.parametrize('form', ['squared', 'distance'])
def test_per_sheep_builder_matches_single_graph(n, m, n_zones, n_pens, collision, separation, form):
    rng = np.random.default_rng(n * 7 + m)
    model = SheepModel(goal=tuple(rng.uniform(-1, 1, 2)))
    kw = dict(
        zones=[ProtectedZone(tuple(rng.uniform(-1, 1, 2)), 0.3) for _ in range(n_zones)],
        pens=[Pen((0.0, 0.1), 2.0 + 0.1 * k) for k in range(n_pens)],
        collision=collision,
        dog_separation=0.2 if separation else None,
        p1=1.7,
        p2=2.3,
        gamma=1.3,
        collision_form=form,
    )
    graph = HerdingController.of(model, n, m, builder='graph', compile=False, **kw)
    mapped = HerdingController.of(model, n, m, builder='per_sheep', compile=False, **kw)
    assert graph.n_rows == mapped.n_rows
    np.testing.assert_array_equal(graph.rows.degree, mapped.rows.degree)
    for _ in range(3):
        xs, xd = rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-1.5, 1.5, (m, 2))
        for got, want in zip(mapped.all_constraints(xs, xd), graph.all_constraints(xs, xd)):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
        for got, want in zip(mapped.barrier_values(xs, xd), graph.barrier_values(xs, xd)):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
        a, g = mapped.solve(xs, xd), graph.solve(xs, xd)
        assert a.status == g.status
        np.testing.assert_allclose(a.u, g.u, atol=1e-6)


def test_per_sheep_builder_rejects_custom_barriers():
    with pytest.raises(ValueError, match='custom'):
        HerdingController.of(
            SheepModel(),
            2,
            1,
            barriers=[CustomBarrier(lambda xs, xd: xs[:, 0])],
            builder='per_sheep',
            compile=False,
        )


def test_buffered_function_reads_a_bound_array_in_place():
    from herding_ros.core.codegen import BufferedFunction

    x = ca.SX.sym('x', 3)
    fn = BufferedFunction(ca.Function('twice', [x], [2 * x]))
    shared = np.array([1.0, 2.0, 3.0])
    fn.bind_input(0, shared)
    shared[:] = [4.0, 5.0, 6.0]  # written by "another function"
    np.testing.assert_array_equal(fn()[0], [8.0, 10.0, 12.0])
    with pytest.raises(ValueError, match='3 values'):
        fn.bind_input(0, np.zeros(4))
    with pytest.raises(ValueError, match='float64'):
        fn.bind_input(0, np.zeros(3, dtype=np.float32))


def test_wall_rows_keep_dogs_inside_and_match_finite_differences():
    """ArenaWalls: hard first-order rows; a dog driven at a wall is slowed to gamma * h."""
    from herding_ros import HerdingController, ProtectedZone, SheepModel
    from herding_ros.core.barriers import ArenaWalls

    walls = ArenaWalls((-1.0, 1.0, -1.0, 1.0), margin=0.1)
    ctrl = HerdingController.of(
        SheepModel(),
        1,
        1,
        zones=[ProtectedZone((5.0, 5.0), 0.3)],
        walls=walls,
        collision=False,
        gamma=5.0,
        compile=False,
    )
    sheep, dog = np.array([[-0.5, -0.5]]), np.array([[0.8, 0.0]])  # 0.1 m from the wall
    A, b = ctrl.all_constraints(sheep, dog)
    sl = ctrl.rows.slices['walls']
    assert sl.stop - sl.start == 4 and not ctrl.rows.soft[sl].any()
    res = ctrl.solve(sheep, dog, u_nominal=[[10.0, 0.0]])  # straight at x = 1
    assert res.ok and res.u[0, 0] == pytest.approx(5.0 * (0.9 - 0.8), abs=1e-6)
    h, hd, _ = ctrl.barrier_values(sheep, dog)
    assert h[sl] == pytest.approx([0.8 + 0.9, 0.9 - 0.8, 0.0 + 0.9, 0.9 - 0.0])
    assert ctrl.n_paper_rows == sl.start  # constraints(): paper rows only
    with pytest.raises(ValueError, match='arena'):
        ArenaWalls((1.0, -1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match='margin'):
        ArenaWalls((-1.0, 1.0, -1.0, 1.0), margin=1.5)
