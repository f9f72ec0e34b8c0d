"""The perfect network's compiled ADMM rounds are the numpy rounds they stand for."""

import numpy as np
import pytest

from herding_ros import ControlSpec, make_policy
from herding_ros.control import team
from herding_ros.core import team_rounds
from herding_ros.core.team_qp import SharingADMM, split_rows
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


def _state(rng, n, m):
    r, a = rng.uniform(0.45, 0.9, n), rng.uniform(-np.pi, np.pi, n)
    sheep = np.c_[r * np.cos(a), r * np.sin(a)]
    return sheep, sheep.mean(axis=0) + rng.uniform(-0.8, 0.8, (m, 2))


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
