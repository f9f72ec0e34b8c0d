"""The offset-point map (label omega): M by finite differences, inverse, limits."""

import math

import numpy as np
import pytest

from herding_ros import offset_point, offset_point_command, unicycle_step
from herding_ros.core.unicycle import offset_point_velocity, offset_points


@pytest.mark.parametrize('theta', [0.0, 0.7, -2.5, 3.1])
def test_paper_M_matches_finite_differences_of_kinematics(theta):
    d, v, w, dt = 0.06, 0.3, 1.7, 1e-6
    pose = np.array([0.4, -0.2, theta])
    p0 = offset_point(*pose, d)
    p1 = offset_point(*unicycle_step(pose, v, w, dt), d)
    fd = (np.array(p1) - np.array(p0)) / dt
    np.testing.assert_allclose(fd, offset_point_velocity(v, w, theta, d), atol=1e-5)


@pytest.mark.parametrize('theta', np.linspace(-3, 3, 7))
def test_command_inverts_M(theta):
    u = np.array([0.25, -0.4])
    v, w = offset_point_command(u, theta, 0.06)
    np.testing.assert_allclose(offset_point_velocity(v, w, theta, 0.06), u, atol=1e-12)


def test_limits_scale_both_and_keep_direction():
    u, theta, d = np.array([0.1, 0.5]), 0.2, 0.06
    v, w = offset_point_command(u, theta, d, max_v=0.05, max_omega=2.0)
    assert abs(v) <= 0.05 + 1e-12 and abs(w) <= 2.0 + 1e-12
    moved = np.array(offset_point_velocity(v, w, theta, d))
    cos = moved @ u / np.linalg.norm(moved) / np.linalg.norm(u)
    assert cos == pytest.approx(1.0, abs=1e-12)


def test_offset_points_vectorised_matches_scalar():
    poses = np.array([[0, 0, 0.3], [1, 2, -1.0]])
    np.testing.assert_allclose(offset_points(poses, 0.1), [offset_point(*p, 0.1) for p in poses])


def test_unicycle_step_straight_and_turning():
    np.testing.assert_allclose(unicycle_step(np.array([0, 0, 0.0]), 1.0, 0.0, 2.0), [2, 0, 0])
    end = unicycle_step(np.array([0, 0, 0.0]), 1.0, math.pi, 1.0)  # half circle, r = 1/pi
    np.testing.assert_allclose(end, [0, 2 / math.pi, math.pi], atol=1e-12)


@pytest.mark.parametrize(
    'args,match',
    [
        (([np.nan, 0], 0.0, 0.06), 'finite'),
        (([1, 0], 0.0, 0.0), 'offset distance'),
        (([1, 0], 0.0, -1.0), 'offset distance'),
        (([1, 0, 2], 0.0, 0.06), 'two finite'),
        (([1, 0], float('inf'), 0.06), 'theta'),
    ],
)
def test_bad_inputs_raise(args, match):
    with pytest.raises(ValueError, match=match):
        offset_point_command(*args)


def test_diff_drive_limit_saturates_v_and_omega_together():
    from herding_ros.core.unicycle import diff_drive_limit, wheel_speeds

    b, top = 0.1054, 0.8
    for v, w in [(1.0, 0.0), (0.5, 10.0), (-0.3, -20.0), (0.1, 0.5)]:
        lv, lw = diff_drive_limit(v, w, b, top)
        left, right = wheel_speeds(lv, lw, b)
        assert max(abs(left), abs(right)) <= top + 1e-12
        if abs(v) + 0.5 * b * abs(w) > top:  # saturated: same ratio, on the limit
            assert lv * w == pytest.approx(lw * v) and max(abs(left), abs(right)) == pytest.approx(
                top
            )
        else:
            assert (lv, lw) == (v, w)


def test_accelerate_wheels_bounds_the_change_and_keeps_its_shape():
    from herding_ros.core.unicycle import accelerate_wheels

    assert accelerate_wheels((0.0, 0.0), (0.1, -0.05), 0.2) == (0.1, -0.05)
    left, right = accelerate_wheels((0.0, 0.0), (1.0, 0.5), 0.1)
    assert (left, right) == pytest.approx((0.1, 0.05))
