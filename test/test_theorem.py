"""Theorem 1 (theorem_caseA), one dog and one sheep: A^H never vanishes.

The proof prints det(J_11^D) = -2 k_D^2 / |x_D - x_S|^3.  Deriving J^D = -k_D (I - 3 r r^T /
|r|^2) / |r|^3 gives eigenvalues -k_D / |r|^3 and 2 k_D / |r|^3, so the determinant is
-2 k_D^2 / |r|^6: the printed exponent 3 is a typo.  Both facts are checked here.
"""

import casadi as ca
import numpy as np
import pytest

from herding_ros import HerdingController, ProtectedZone, SheepModel


def jacobian_dog(model, xs, xd):
    s, d = ca.SX.sym('s', 1, 2), ca.SX.sym('d', 1, 2)
    fn = ca.Function('J', [s, d], [ca.jacobian(model.symbolic_velocity(s, d).T, d.T)])
    return np.array(fn(xs, xd))


@pytest.mark.parametrize('seed', range(5))
def test_det_JD_is_minus_two_kd_squared_over_r_to_the_sixth(seed):
    rng = np.random.default_rng(seed)
    model = SheepModel(k_d=rng.uniform(0.01, 1.0))
    xs, xd = rng.uniform(-2, 2, (1, 2)), rng.uniform(-2, 2, (1, 2))
    r = np.linalg.norm(xs - xd)
    det = np.linalg.det(jacobian_dog(model, xs, xd))
    assert det == pytest.approx(-2 * model.k_d**2 / r**6, rel=1e-9)
    if abs(r - 1.0) > 0.05:
        assert det != pytest.approx(-2 * model.k_d**2 / r**3, rel=1e-3)


def test_AH_never_vanishes_for_one_dog_one_sheep():
    rng = np.random.default_rng(11)
    model = SheepModel()
    ctrl = HerdingController.of(model, 1, 1, zones=[ProtectedZone((0, 0), 0.3)], compile=False)
    smallest = np.inf
    for _ in range(2000):
        xs = rng.uniform(-3, 3, (1, 2))
        if np.linalg.norm(xs) <= 0.3:
            continue
        xd = xs + rng.normal(size=(1, 2)) * rng.uniform(0.01, 3)
        A, _ = ctrl.constraints(xs, xd)
        # |A^H| >= |x_P - x_S| * smallest singular value of J^D = |x_S| * k_D / r^3.
        r = np.linalg.norm(xs - xd)
        bound = np.linalg.norm(xs) * model.k_d / r**3
        assert np.linalg.norm(A) >= bound * (1 - 1e-9)
        smallest = min(smallest, np.linalg.norm(A) / bound)
    assert smallest >= 1 - 1e-9
