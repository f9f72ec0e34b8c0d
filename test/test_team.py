"""Dogs that decide for themselves: distributed (ADMM) and allocated kinds, the team network."""

import csv

import numpy as np
import pytest

from herding_ros import ControlSpec, make_policy
from herding_ros.control.registry import build_controller
from herding_ros.control.settings import TeamNetworkSettings
from herding_ros.control.team import TeamNetwork, allocate
from herding_ros.core import team_qp
from herding_ros.core.team_qp import local_qp, split_rows
from herding_ros.study.montecarlo import main as montecarlo


def _state(rng, n, m):
    """Sheep 0.45-0.9 m from the zone at the origin, dogs around them: a herding state
    (near the zone, so that its rows bind)."""
    r, a = rng.uniform(0.45, 0.9, n), rng.uniform(-np.pi, np.pi, n)
    sheep = np.c_[r * np.cos(a), r * np.sin(a)]
    dogs = sheep.mean(axis=0) + rng.uniform(-0.8, 0.8, (m, 2))
    return sheep, dogs


def _solved_pairs(spec_kw, n, m, count, seed):
    """States where the centralized QP is solved with some row active and commands a dog
    can drive (at most 2 m/s: ADMM's rounds grow with the command's size), and its answer."""
    rng = np.random.default_rng(seed)
    spec = ControlSpec(controller='paper', **spec_kw)
    ctrl = build_controller(spec, n, m, compile=False)
    out = []
    while len(out) < count:
        sheep, dogs = _state(rng, n, m)
        central = make_policy(spec, sheep, dogs, ctrl)
        try:
            res = central(sheep, dogs)
        except ValueError:
            continue
        if res.status == 'solved' and res.solver_called and np.abs(res.u).max() <= 2.0:
            out.append((sheep, dogs, res.u))
    return out


@pytest.mark.parametrize('n, m', [(3, 2), (3, 3), (5, 3)])
def test_distributed_with_enough_rounds_is_the_centralized_qp(n, m):
    """Perfect network, many ADMM rounds: within 1e-6 (relative to the command's size)."""
    kw = dict(p1=3.0, p2=3.0, collision=True, dog_separation=None)  # no shared safety rows
    spec = ControlSpec(controller='distributed', team_iterations=4000, team_tolerance=0, **kw)
    ctrl = build_controller(spec, n, m, compile=False)
    for sheep, dogs, u in _solved_pairs(kw, n, m, 3, seed=n * 10 + m):
        out = make_policy(spec, sheep, dogs, ctrl)(sheep, dogs)
        assert out.ok and out.status == 'solved'
        assert np.abs(out.u - u).max() <= 1e-6 * max(1.0, np.abs(u).max())


def test_a_nominal_that_keeps_every_row_is_taken_without_a_round():
    """Where the centralized QP finds the nominal feasible, so do the dogs on a perfect
    network: the command is the nominal and no round is run.  On a lossy network the rounds
    run (each dog on what it heard)."""
    rng = np.random.default_rng(5)
    kw = dict(p1=3.0, p2=3.0, dog_separation=None)
    central_spec = ControlSpec(controller='paper', **kw)
    found = 0
    while found < 3:
        sheep, dogs = _state(rng, 3, 2)
        sheep = sheep * 3.0  # farther out: often every row holds at the nominal (zero)
        try:
            central = make_policy(central_spec, sheep, dogs)(sheep, dogs)
        except ValueError:
            continue
        if central.solver_called or not central.ok or np.abs(central.u).max() > 0:
            continue
        found += 1
        out = make_policy(ControlSpec(controller='distributed', **kw), sheep, dogs)(sheep, dogs)
        assert out.ok and out.iterations == 0
        np.testing.assert_array_equal(out.u, np.zeros((2, 2)))
        lossy = ControlSpec(controller='distributed', comm_latency=0.05, comm_drop=0.3, **kw)
        assert make_policy(lossy, sheep, dogs)(sheep, dogs).iterations == 20


def test_distributed_practical_rows_match_the_centralized_practical_qp():
    """Soft zone rows (slack priced as the QP prices it), octagon and box local."""
    rng = np.random.default_rng(3)
    kw = dict(dog_max_speed=0.3, p1=3.0, p2=3.0, dog_separation=None)
    checked = 0
    practical = ControlSpec(controller='practical', **kw)
    spec = ControlSpec(
        controller='distributed',
        team_controller='practical',
        team_iterations=4000,
        team_tolerance=0,
        **kw,
    )
    ctrl = build_controller(practical, 3, 2, compile=False)
    while checked < 3:
        sheep, dogs = _state(rng, 3, 2)
        central = make_policy(practical, sheep, dogs, ctrl)(sheep, dogs)
        if central.status != 'solved' or not central.solver_called:
            continue
        out = make_policy(spec, sheep, dogs, ctrl)(sheep, dogs)
        assert np.abs(out.u - central.u).max() <= 1e-6
        checked += 1


def test_each_dog_holds_its_own_rows_after_a_single_round():
    """One round, a lossy network: every dog's command keeps its collision rows and its
    speed box exactly (only the shared zone rows wait for agreement)."""
    rng = np.random.default_rng(5)
    spec = ControlSpec(
        controller='distributed',
        team_controller='practical',
        dog_max_speed=0.3,
        team_iterations=1,
        comm_drop=0.5,
        comm_latency=0.1,
    )
    sheep, dogs = _state(rng, 4, 3)
    policy = make_policy(spec, sheep, dogs)
    ctrl = policy.controller
    for _ in range(5):
        out = policy(sheep, dogs)
        A, b = ctrl.all_constraints(sheep, dogs)
        sl = ctrl.rows.slices['collision']
        assert (A[sl] @ out.u.ravel() - b[sl]).max() <= 1e-7
        assert np.abs(out.u).max() <= ctrl.velocity_box + 1e-12
        dogs = dogs + 0.02 * out.u


def test_local_qp_is_exact_in_the_plane():
    """Against brute force on a fine grid of the feasible set."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        H = np.diag(rng.uniform(1, 3, 2))
        q = rng.normal(size=2)
        G = rng.normal(size=(5, 2))
        h = rng.uniform(0.1, 1.0, 5)  # the origin is feasible
        u = local_qp(H, q, G, h)
        assert (G @ u <= h + 1e-9).all()
        grid = np.stack(np.meshgrid(*[np.linspace(-3, 3, 301)] * 2), -1).reshape(-1, 2)
        grid = grid[(grid @ G.T <= h).all(axis=1)]
        cost = 0.5 * np.einsum('ij,jk,ik->i', grid, H, grid) - grid @ q
        assert 0.5 * u @ H @ u - q @ u <= cost.min() + 1e-9
    assert (
        local_qp(np.eye(2), np.zeros(2), np.array([[1.0, 0], [-1.0, 0]]), np.array([-1.0, -1.0]))
        is None
    )


def test_the_float_enumeration_of_a_few_rows_is_numpys(monkeypatch):
    """The local QP's few-row path picks the point the array path picks, or None with it."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        M = rng.normal(size=(2, 2))
        H = M @ M.T + 0.5 * np.eye(2)
        Hi = np.linalg.inv(H)
        q = rng.normal(size=2) * 3
        k = int(rng.integers(1, team_qp.SMALL + 1))
        G, h = rng.normal(size=(k, 2)), rng.normal(size=k)
        few = team_qp._best_of(H, Hi, q, G, h)
        monkeypatch.setattr(team_qp, 'SMALL', 0)
        full = team_qp._best_of(H, Hi, q, G, h)
        monkeypatch.undo()
        assert (few is None) == (full is None)
        if few is not None:
            np.testing.assert_allclose(few, full, atol=1e-9)


def test_rows_that_cannot_all_hold_are_broken_least_with_a_relax_price():
    """Two rows no u meets (u_x <= -1 and u_x >= 1): without a price the dog stops (None),
    with one it gets the command that breaks them least, finite and between them."""
    H, q = 2.0 * np.eye(2), np.array([0.6, 0.2])
    G, h = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0])
    assert local_qp(H, q, G, h) is None
    u = team_qp.relaxed_local_qp(H, q, G, h, 1e5)
    assert np.isfinite(u).all() and abs(u[0]) < 1e-3 and abs(u[1] - 0.1) < 1e-9

    # a point off the answer costs more (the relaxed objective is convex)
    def cost(v):
        return 0.5 * v @ H @ v - q @ v + 1e5 * np.sum(np.maximum(G @ v - h, 0) ** 2)

    for d in np.random.default_rng(0).normal(size=(20, 2)) * 1e-2:
        assert cost(u) <= cost(u + d) + 1e-9
    copy = team_qp.SharingADMM(0, 1, 0, relax=1e5)
    rows = team_qp.TeamRows(np.zeros((0, 2)), np.zeros(0), np.zeros(0), [(G, h)], np.zeros((1, 2)))
    assert copy.propose(rows) is not None and copy.relaxations == 1
    assert team_qp.SharingADMM(0, 1, 0).propose(rows) is None


def test_a_tick_ends_its_rounds_once_the_residuals_fall_below_the_tolerance():
    """On a perfect network the rounds stop at the tolerance (fewer rounds, a command
    within a few tolerances of every round's); at 0 every round runs."""
    sheep, dogs = _state(np.random.default_rng(2), 3, 3)
    kw = dict(controller='distributed', p1=3.0, p2=3.0, dog_separation=None, team_iterations=400)
    full = make_policy(ControlSpec(**kw, team_tolerance=0), sheep, dogs)
    early = make_policy(ControlSpec(**kw, team_tolerance=1e-4), sheep, dogs)
    a, b = full(sheep, dogs), early(sheep, dogs)
    assert early.copies[0].rounds < full.copies[0].rounds == 400
    assert max(early.copies[0].residuals) < 1e-4
    assert np.abs(a.u - b.u).max() < 1e-2 * max(1.0, np.abs(a.u).max())


def test_agreed_rows_hold_without_a_tolerance():
    """Once a tick's rounds have agreed (primal residual under the margin), every hard
    coupled row holds at the command exactly: the agreement is made that far inside the
    rows.  Without the margin the converged command sits on either side of an active row
    by rounding (a sheep held on the boundary then counts as a breach): with
    ``AGREEMENT_MARGIN`` 0 this test fails on these states."""
    kw = dict(p1=3.0, p2=3.0, dog_separation=None)
    spec = ControlSpec(controller='distributed', **kw)
    ctrl = build_controller(spec, 2, 6, compile=False)
    violations = []
    for sheep, dogs, _ in _solved_pairs(kw, 2, 6, 8, seed=26):
        policy = make_policy(spec, sheep, dogs, ctrl)
        for _ in range(30):  # the same state, tick after tick: warm-started rounds agree
            out = policy(sheep, dogs)
        assert policy.copies[0].residuals[0] * 6 < team_qp.FEASIBLE
        violations.append(out.max_violation)
    assert max(violations) == 0.0


def test_split_rows_hold_each_dogs_share():
    """A dog-dog row a1 u1 + a2 u2 <= b becomes a_k u_k <= b / 2 for each dog (rows at
    unit norm, as the QP holds them)."""
    A = np.array([[1.0, 0.0, -1.0, 0.0]])
    rows = split_rows(A, np.array([0.4]), np.zeros(1), 2, split=np.array([True]))
    assert rows.coupled.shape[0] == 0
    for k, sign in ((0, 1.0), (1, -1.0)):
        G, h = rows.local[k]
        np.testing.assert_allclose(G * np.sqrt(2), [[sign, 0.0]])
        np.testing.assert_allclose(h * np.sqrt(2), [0.2])


def test_a_margin_pulls_the_hard_coupled_rows_in_and_violation_reads_their_own_bound():
    """Hard coupled rows are agreed on ``margin`` inside b; soft ones keep their b; a
    command is judged against the rows' own bound."""
    A = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]]) / np.sqrt(2)
    rows = split_rows(A, np.array([0.5, 0.5]), np.array([0.0, 4.0]), 2, margin=1e-3)
    np.testing.assert_allclose(rows.b, [0.5 - 1e-3, 0.5])
    np.testing.assert_allclose(rows.bound, [0.5, 0.5])
    at_bound = np.array([[0.25, 0.0], [0.25, 0.0]]) * np.sqrt(2)  # row 0 exactly at b
    assert rows.violation(at_bound) < 1e-12
    assert abs(rows.violation(1.1 * at_bound) - 0.05) < 1e-12


def test_the_team_network_delays_drops_and_limits_by_seed():
    perfect = TeamNetwork(2, TeamNetworkSettings())
    perfect.send(0, 0.0, np.array([1.0, 2.0]))
    assert perfect.view(1, 0.0)[0][1].tolist() == [1.0, 2.0]
    late = TeamNetwork(2, TeamNetworkSettings(comm_latency=0.05))
    late.send(0, 0.0, np.array([1.0, 2.0]))
    assert late.view(1, 0.04)[0] is None and late.view(1, 0.05)[0] is not None
    slow = TeamNetwork(2, TeamNetworkSettings(comm_rate=10.0))
    slow.send(0, 0.0, np.array([1.0, 0.0]))
    slow.send(0, 0.05, np.array([2.0, 0.0]))  # within 1/rate: not sent
    assert slow.view(1, 0.06)[0][1][0] == 1.0
    heard = []
    for seed in (1, 1, 2):
        lossy = TeamNetwork(2, TeamNetworkSettings(comm_drop=0.5), seed)
        got = 0
        for r in range(200):
            lossy.send(0, r * 0.01, np.array([float(r), 0.0]))
            got += lossy.view(1, r * 0.01)[0] is not None and lossy.view(1, r * 0.01)[0][1][0] == r
        heard.append(got)
    assert heard[0] == heard[1] != heard[2] and 60 < heard[0] < 140


def test_allocation_gives_each_sheep_one_dog_and_groups_when_sheep_outnumber_dogs():
    rng = np.random.default_rng(0)
    sheep, dogs = rng.uniform(-1, 1, (3, 2)), rng.uniform(-1, 1, (4, 2))
    alloc = allocate(sheep, dogs, None)
    assert len(set(alloc.tolist())) == 3
    sheep = rng.uniform(-1, 1, (7, 2))
    alloc = allocate(sheep, dogs, None)
    assert np.bincount(alloc, minlength=4).max() <= 2 and (alloc >= 0).all()
    assert allocate(sheep + 1e-3, dogs, alloc).tolist() == alloc.tolist()  # kept


@pytest.mark.parametrize('kind', ['distributed', 'allocated'])
def test_team_kinds_run_a_study_with_the_dog_effort_column(tmp_path, kind):
    out = tmp_path / kind
    code = montecarlo(
        [
            '--sheep', '2', '--dogs', '2', '--runs', '2', '--set', 'duration=4',
            '--controller', f'paper,{kind}', '--seed', '0', '--workers', '1', '--out', str(out),
        ]
    )  # fmt: skip
    assert code == 0
    rows = list(csv.DictReader(open(out / 'results.csv')))
    assert {r['controller'] for r in rows} == {'paper', kind}
    assert all(float(r['dog_effort']) > 0 for r in rows)


@pytest.mark.parametrize(
    'setting, word',
    [
        ('team_iterations=0', 'team_iterations'),
        ('team_iterations=2.5', 'team_iterations'),
        ('comm_drop=1', 'comm_drop'),
        ('comm_drop=-0.1', 'comm_drop'),
        ('comm_latency=-1', 'comm_latency'),
        ('team_controller=predictive', 'team_controller'),
    ],
)
def test_bad_team_settings_are_refused_by_name(tmp_path, capsys, setting, word):
    with pytest.raises(SystemExit) as exc:
        montecarlo(
            ['--sheep', '2', '--dogs', '2', '--runs', '1', '--controller', 'distributed',
             '--set', setting, '--out', str(tmp_path / 'x')]
        )  # fmt: skip
    assert exc.value.code == 2
    assert word in capsys.readouterr().err


def test_the_perfect_network_shortcut_is_every_copy_agreeing_on_its_own():
    """One sharing step copied to every dog equals every dog's own step on a network
    that delivers everything at once (a rate no round reaches), up to rounding: the
    shared rounds are compiled."""
    rng = np.random.default_rng(12)  # a state whose zone rows bind: the rounds matter
    sheep, dogs = _state(rng, 3, 3)
    kw = dict(controller='distributed', p1=3.0, p2=3.0, dog_separation=None, team_iterations=30)
    kw['team_tolerance'] = 0  # every round on both paths (the rate-limited one runs them all)
    u = []
    for extra in ({}, {'comm_rate': 1e6}):
        policy = make_policy(ControlSpec(**kw, **extra), sheep, dogs)
        xd, ticks = dogs.copy(), []
        for _ in range(3):
            out = policy(sheep, xd)
            xd = xd + 0.02 * out.u
            ticks.append(out.u)
        u.append(np.array(ticks))
    assert np.abs(u[0]).max() > 0.5
    np.testing.assert_allclose(u[0], u[1], rtol=0, atol=1e-12)


@pytest.mark.parametrize('kind', ['distributed', 'allocated'])
def test_a_lossy_network_reaches_the_simulated_dogs(kind):
    """With latency and drops the dogs act on what the network delivered: the commands
    differ from the perfect network's, and a seed gives the same ones again."""
    sheep, dogs = _state(np.random.default_rng(0), 3, 3)
    kw = dict(controller=kind, p1=3.0, p2=3.0, dog_separation=None, team_iterations=5)
    lossy = {'comm_latency': 0.05, 'comm_drop': 0.3}
    runs = []
    for extra in ({}, lossy, lossy):
        policy = make_policy(ControlSpec(**kw, **extra), sheep, dogs)
        xs, xd, out = sheep.copy(), dogs.copy(), []
        for _ in range(10):
            u = policy(xs, xd).u
            out.append(u)
            xd = xd + 0.02 * u
            xs = xs + 0.02 * policy.controller.model.velocity(xs, xd)
        runs.append(np.array(out))
    assert np.abs(runs[0]).max() > 0.1  # the zone rows bind: teammates' proposals matter
    assert not np.allclose(runs[0], runs[1]) and np.array_equal(runs[1], runs[2])


def test_auto_rounds_grow_with_the_zones_where_every_round_is_exchanged():
    """'auto': 20 rounds for each zone and pen in simulation (every round's proposals
    exchanged), 20 over ROS (teammates heard once a tick); a number is taken as it is."""
    two = dict(controller='distributed', zones=[(0.0, 0.0, 0.3), (1.5, 0.0, 0.3)])
    spec = ControlSpec(**two, pens=[(0.5, 0.5, 1.5)])
    assert spec.team_iterations == 'auto'
    assert spec.rounds_per_tick() == 60 and spec.rounds_per_tick(exchanged=False) == 20
    assert ControlSpec(controller='distributed').rounds_per_tick() == 20
    assert ControlSpec(**two, team_iterations=7).rounds_per_tick(exchanged=False) == 7
    sheep, dogs = _state(np.random.default_rng(1), 3, 2)
    assert make_policy(ControlSpec(**two), sheep, dogs).iterations == 40
    assert make_policy(ControlSpec(**two), sheep, dogs, team_members=[0]).iterations == 20
