"""The perfect network's compiled ADMM rounds are the numpy rounds they stand for."""

import numpy as np
import pytest
from test_team import _state

from herding_ros import ControlSpec, make_policy
from herding_ros.control import team
from herding_ros.core import team_rounds
from herding_ros.core.local_polygon import local_optimum_function, local_polygon
from herding_ros.core.team_qp import SharingADMM, local_qp, split_rows
from herding_ros.core.team_rounds import shared_rounds


def numpy_rounds(copy, rows, iterations, tolerance=0.0, compile='auto'):
    """The definition: every dog's ``propose_all`` then ``agree``, round by round."""
    failed = False
    for _ in range(iterations):
        own, stranded = copy.propose_all(rows)
        failed |= bool(stranded.any())
        copy.agree(rows, own)
        if max(copy.residuals) < tolerance:
            break
    return copy.proposals.copy(), failed


def _commands(monkeypatch, rounds, spec, sheep, dogs, ticks=12):
    """The commands of ``ticks`` ticks of a simulated run with ``rounds`` as the rounds."""
    monkeypatch.setattr(team, 'shared_rounds', rounds)
    policy = make_policy(spec, sheep, dogs)
    xs, xd, out = sheep.copy(), dogs.copy(), []
    for _ in range(ticks):
        res = policy(xs, xd)
        out.append((res.u, res.status, policy.copies[0].rounds, policy.copies[0].rho))
        xd = xd + 0.02 * res.u
        xs = xs + 0.02 * policy.controller.model.velocity(xs, xd)
    return out


CASES = [
    dict(controller='distributed', p1=3.0, p2=3.0, collision=False),  # coupled rows only
    dict(controller='distributed', p1=3.0, p2=3.0, collision=True),  # local rows that bind
    dict(controller='distributed', team_controller='practical', dog_max_speed=0.4),  # soft rows
    dict(controller='distributed', p1=3.0, p2=3.0, team_iterations=45),  # several calls a tick
    dict(controller='distributed', p1=3.0, p2=3.0, team_iterations=60, team_tolerance=1e-3),
]


@pytest.mark.parametrize('kw', CASES)
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_compiled_rounds_are_the_numpy_rounds(monkeypatch, kw, seed):
    """Same commands up to rounding, same status, rounds and rho, tick after tick (rho
    balancing included: twelve ticks of 20 rounds pass its first 100 rounds)."""
    rng = np.random.default_rng(seed)
    sheep, dogs = _state(rng, int(rng.integers(2, 6)), int(rng.integers(2, 5)))
    spec = ControlSpec(dog_separation=None, **kw)
    want = _commands(monkeypatch, numpy_rounds, spec, sheep, dogs)
    got = _commands(monkeypatch, shared_rounds, spec, sheep, dogs)
    assert max(np.abs(u).max() for u, *_ in want) > 0.05  # the rows bind: rounds matter
    for (u0, s0, r0, rho0), (u1, s1, r1, rho1) in zip(want, got):
        assert (s0, r0, rho0) == (s1, r1, rho1)
        assert np.abs(u0 - u1).max() <= 1e-9 * max(1.0, np.abs(u0).max())


def test_the_virtual_machine_gives_the_compiled_answer():
    """Without a compiler (compile False) the same rounds run on CasADi's VM."""
    sheep, dogs = _state(np.random.default_rng(4), 4, 3)
    policy = make_policy(ControlSpec(controller='distributed', p1=3.0, p2=3.0), sheep, dogs)
    ctrl = policy.controller
    tick, A, b, price, split = policy.team_rows(sheep, dogs)
    rows = split_rows(A, b, price, ctrl.n_dogs, split, ctrl.velocity_box, tick.u_nominal)
    out = []
    for mode in ('auto', False):
        copy = SharingADMM(0, ctrl.n_dogs, len(rows.b))
        out.append(shared_rounds(copy, rows, 20, 0.0, mode)[0])
    assert np.abs(out[0]).max() > 0.05
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-12)


def test_sizes_are_padded_to_powers_of_two():
    assert [team_rounds._padded(n) for n in (0, 1, 2, 3, 5, 8, 9)] == [0, 1, 2, 4, 8, 8, 16]


def _one_process(monkeypatch, rounds, spec, sheep, dogs, ticks=12):
    """A ROS process running dog 1 alone: its teammates heard between ticks (their
    proposals move a little each tick, one of them lost for a while)."""
    monkeypatch.setattr(team, 'own_rounds', rounds)
    policy = make_policy(spec, sheep, dogs, team_members=[1])
    xs, xd, out = sheep.copy(), dogs.copy(), []
    for tick in range(ticks):
        for j in (0, 2):
            policy.hear(j, [0.1 * np.cos(tick + j), 0.1 * np.sin(tick)])
        policy.lost = {2} if 4 <= tick < 7 else set()
        res = policy(xs, xd)
        out.append((res.u, res.status, policy.copies[1].rounds, policy.copies[1].rho))
        xd = xd + 0.02 * res.u
        xs = xs + 0.02 * policy.controller.model.velocity(xs, xd)
    return out


@pytest.mark.parametrize('kw', CASES[:3])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_one_dogs_compiled_rounds_are_its_numpy_rounds(monkeypatch, kw, seed):
    """A dog alone in its process (over ROS): the compiled rounds are the per-dog numpy
    rounds (``own_rounds`` doing none of them) up to rounding."""
    rng = np.random.default_rng(seed)
    sheep, dogs = _state(rng, int(rng.integers(2, 6)), 3)
    spec = ControlSpec(dog_separation=None, **kw)
    want = _one_process(monkeypatch, lambda *a, **k: (0, False), spec, sheep, dogs)
    got = _one_process(monkeypatch, team_rounds.own_rounds, spec, sheep, dogs)
    assert max(np.abs(u[1]).max() for u, *_ in want) > 0.05
    for (u0, s0, r0, rho0), (u1, s1, r1, rho1) in zip(want, got):
        assert (s0, r0, rho0) == (s1, r1, rho1)
        assert np.abs(u0 - u1).max() <= 1e-9 * max(1.0, np.abs(u0).max())


def _random_rows(rng, L):
    """L rows in the plane: a mix of unit, shorter (a split row's part), parallel pairs
    and rows far off; some sets admit no point."""
    angles = rng.uniform(-np.pi, np.pi, L)
    G = np.c_[np.cos(angles), np.sin(angles)] * rng.choice([1.0, 2**-0.5], L)[:, None]
    if L >= 2 and rng.random() < 0.3:
        G[1] = -G[0]  # a parallel pair: a strip, or nothing
    h = rng.normal(1.0, 0.7, L)
    return G, h


@pytest.mark.parametrize('L', [1, 2, 3, 6, 12])
def test_the_graphs_local_qp_is_local_qp(L):
    """On random rows, Hessians and linear terms: where the graph answers, it is
    ``local_qp``'s optimum; it says 'no point' exactly where ``local_qp`` finds none;
    and it answers nearly every case (what it leaves to numpy is rare)."""
    rng = np.random.default_rng(L)
    solve = local_optimum_function(L)
    answered = cases = 0  # of the cases with a point
    for _ in range(40):
        G, h = _random_rows(rng, L)
        slots, empty = local_polygon(G[None], h[None])
        for _ in range(10):
            a = rng.normal(size=2)
            H = 2.0 * np.eye(2) + rng.uniform(0, 5) * np.outer(a, a)
            q = rng.normal(size=2) * rng.uniform(0.1, 30)
            want = local_qp(H, q, G, h)
            u, unresolved = solve(H, q, slots, float(empty[0]))
            u = np.array(u).ravel()
            assert bool(empty[0]) == (want is None)
            cases += want is not None
            if want is not None and not float(unresolved):
                answered += 1
                assert np.abs(u - want).max() <= 1e-9 * max(1.0, np.abs(want).max())
    assert cases >= 100 and answered >= 0.9 * cases, (answered, cases)
