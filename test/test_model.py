"""The sheep model (label sheepdynamics): numeric and symbolic evaluations agree."""

import casadi as ca
import numpy as np
import pytest

from herding_ros import CoincidentAgentsError, SheepModel


def reference_velocity(model, xs, xd):
    """Direct transcription of sheepdynamics, one sheep at a time."""
    out = np.zeros_like(xs)
    for i, xi in enumerate(xs):
        v = model.k_g * (np.array(model.goal) - xi)
        for j, xj in enumerate(xs):
            if j != i:
                d = xj - xi
                v += model.k_s * (1 - model.r_s**3 / np.linalg.norm(d) ** 3) * d
        for xk in xd:
            d = xi - xk
            v += model.k_d * d / np.linalg.norm(d) ** 3
        out[i] = v
    return out


@pytest.mark.parametrize('n,m', [(1, 1), (3, 2), (7, 4)])
def test_numeric_matches_transcription_and_symbolic(n, m):
    rng = np.random.default_rng(n * 10 + m)
    model = SheepModel(k_s=0.4, k_g=0.9, k_d=0.1, r_s=0.2, goal=(0.3, -0.2))
    xs, xd = rng.uniform(-2, 2, (n, 2)), rng.uniform(-2, 2, (m, 2))
    num = model.velocity(xs, xd)
    np.testing.assert_allclose(num, reference_velocity(model, xs, xd), rtol=1e-12, atol=1e-12)
    sx_s, sx_d = ca.SX.sym('s', n, 2), ca.SX.sym('d', m, 2)
    fn = ca.Function('f', [sx_s, sx_d], [model.symbolic_velocity(sx_s, sx_d)])
    np.testing.assert_allclose(np.array(fn(xs, xd)), num, rtol=1e-12, atol=1e-12)


def test_cohesion_repels_inside_safety_radius_and_attracts_outside():
    model = SheepModel(k_s=1.0, k_g=0.0, k_d=0.0, r_s=0.5)
    near = model.velocity([[0, 0], [0.3, 0]], np.zeros((0, 2)))
    far = model.velocity([[0, 0], [0.9, 0]], np.zeros((0, 2)))
    assert near[0, 0] < 0 < far[0, 0]


def test_coincident_agents_raise_clear_error():
    model = SheepModel()
    with pytest.raises(CoincidentAgentsError, match='sheep 0 and sheep 1'):
        model.velocity([[1, 1], [1, 1]], [[0, 0]])
    with pytest.raises(CoincidentAgentsError, match='sheep 0 and dog 0'):
        model.velocity([[1, 1]], [[1, 1]])


@pytest.mark.parametrize(
    'kwargs,match',
    [
        ({'k_s': -1}, 'k_s'),
        ({'k_d': float('nan')}, 'k_d'),
        ({'r_s': 0}, 'r_s'),
        ({'r_s': -0.1}, 'r_s'),
        ({'goal': (1, 2, 3)}, 'goal'),
        ({'goal': (np.inf, 0)}, 'goal'),
    ],
)
def test_bad_gains_are_rejected_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SheepModel(**kwargs)


@pytest.mark.parametrize(
    'xs,match',
    [
        ([[0, 0, 0]], 'shape'),
        ([[np.nan, 0]], 'not finite'),
        ([[np.inf, 0]], 'not finite'),
        ('abc', 'array'),
        (np.zeros((0, 2)), 'at least one'),
    ],
)
def test_bad_positions_are_rejected(xs, match):
    with pytest.raises(ValueError, match=match):
        SheepModel().velocity(xs, [[5, 5]])


@pytest.mark.parametrize('compile_mode', [False, 'auto'])
def test_compiled_integrator_reproduces_numpy_rk4(compile_mode):
    """SheepIntegrator (CasADi, maybe compiled) == sheep_step (numpy), as its docstring says."""
    from herding_ros.sim.simulation import SheepIntegrator, sheep_step

    rng = np.random.default_rng(4)
    model = SheepModel(goal=(0.2, -0.3))
    xs, xd, u = rng.uniform(-2, 2, (5, 2)), rng.uniform(-2, 2, (3, 2)), rng.normal(size=(3, 2))
    integ = SheepIntegrator(SheepModel(), 5, 3, compile=compile_mode)
    integ.set_model(model)  # gains change without rebuilding
    got_s, got_d = integ.advance(xs, xd, u, 0.02, 10)
    x, d = xs.copy(), xd.copy()
    for _ in range(10):
        x, d = sheep_step(model, x, d, u, 0.002), d + 0.002 * u
    np.testing.assert_allclose(got_s, x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got_d, d, rtol=1e-12, atol=1e-12)
