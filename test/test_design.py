"""Design parameters: eq:condition_on_p1 and eq:condition_on_p2."""

import numpy as np
import pytest

from herding_ros import HerdingController, ProtectedZone, SheepModel
from herding_ros.core.design import check_design, choose_p1_p2


def _ctrl():
    return HerdingController.of(
        SheepModel(), 2, 2, zones=[ProtectedZone((0, 0), 0.3)], compile=False
    )


XS = np.array([[1.0, 0.1], [1.1, -0.2]])
XD = np.array([[-1.0, 1.0], [0.5, -1.5]])


def test_chosen_gains_satisfy_both_conditions():
    ctrl = _ctrl()
    p1, p2 = choose_p1_p2(ctrl, XS, XD)
    report = check_design(ctrl, XS, XD, p1, p2)
    assert report.ok, report.violations
    h, hd, hdd = ctrl.barrier_values(XS, XD)
    assert np.all(hd + p1 * h > 0)  # v(0) > 0
    assert np.all(hdd + p1 * hd + p2 * (hd + p1 * h) > 0)  # vd + p2 v > 0 at t = 0


def test_violations_name_the_condition():
    ctrl = _ctrl()
    report = check_design(ctrl, XS, XD, p1=0.1, p2=0.1)
    assert not report.ok
    assert any('eq:condition_on_p1' in v for v in report.violations)
    lower = report.p1_lower
    report = check_design(ctrl, XS, XD, p1=lower * 1.5, p2=1e-3)
    assert any('eq:condition_on_p2' in v for v in report.violations)


def test_sheep_inside_zone_is_left_to_recovery():
    """A row at h <= 0 admits no p1; the others decide the gains and the report names it."""
    ctrl = _ctrl()
    inside = np.array([[0.1, 0.0], [1.0, 0.0]])
    p1, p2 = choose_p1_p2(ctrl, inside, XD)
    report = check_design(ctrl, inside, XD, p1, p2)
    assert report.recovering == [0]
    assert report.ok and np.isfinite([p1, p2]).all()


def test_margin_must_exceed_one():
    with pytest.raises(ValueError, match='margin'):
        choose_p1_p2(_ctrl(), XS, XD, margin=1.0)
