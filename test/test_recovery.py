"""Recovery: a sheep already on the wrong side of a disc is driven out, then held."""

import numpy as np
import pytest

from herding_ros import HerdingController, Pen, ProtectedZone, SheepModel
from herding_ros.control.recovery import Recovery
from herding_ros.core.design import intrusions
from herding_ros.core.row_modifiers import RECOVERY_CLEARANCE
from herding_ros.sim.outcome import Trajectory, outcome_metrics
from herding_ros.sim.scenario import default_arena
from herding_ros.sim.simulation import simulate

ZONE = ProtectedZone((0.0, 0.0), 0.3)


def _ctrl(**options):
    return HerdingController.of(SheepModel(), 1, 1, zones=[ZONE], compile=False, **options)


def test_recovery_targets_stand_behind_the_sheep_seen_from_its_way_out():
    xs = np.array([[0.1, 0.0]])  # inside the zone, its way out is +x
    xd = np.array([[1.5, 0.0]])
    [(k, target)] = Recovery().targets(xs, xd, [ZONE], [], reach=0.2).items()
    np.testing.assert_allclose(target, [-0.1, 0.0])  # towards the centre, 0.2 behind
    pen = Pen((0.0, 0.0), 0.5)
    out = Recovery().targets(np.array([[0.8, 0.0]]), xd, [], [pen], reach=0.2)
    np.testing.assert_allclose(out[0], [1.0, 0.0])  # outside a pen: beyond the sheep
    assert Recovery().targets(np.array([[1.0, 0.0]]), xd, [ZONE], [], reach=0.2) == {}


def test_the_deepest_intruder_gets_the_nearest_dog_and_a_sheep_at_the_centre_too():
    xs = np.array([[0.0, 0.0], [0.25, 0.0]])  # at the centre (deepest), near the edge
    xd = np.array([[0.0, 1.0], [2.0, 0.0]])
    targets = Recovery().targets(xs, xd, [ZONE], [], reach=0.2)
    assert set(targets) == {0, 1}
    np.testing.assert_allclose(targets[0], [0.0, 0.2])  # pushed away from its dog: out at -y
    np.testing.assert_allclose(targets[1], [0.05, 0.0])
    assert intrusions([(0.0, 0.0, 0.3)], [], xs) == [
        (0, 'zone 0', 0.3),
        (1, 'zone 0', pytest.approx(0.05)),
    ]


def test_rows_of_a_sheep_inside_aim_past_the_edge_or_give_way_and_constraints_stay_the_papers():
    xs, xd = np.array([[0.1, 0.05]]), np.array([[1.0, 0.5]])
    hard = _ctrl()
    A, b = hard.constraints(xs, xd)
    assert np.isfinite(b).all()  # the paper's rows, as printed
    out = hard.solve(xs, xd, np.array([[-0.3, 0.0]]))
    assert out.ok and np.isfinite(out.u).all()
    np.testing.assert_allclose(out.u, [[-0.3, 0.0]], atol=1e-6)  # its row gave way
    soft = _ctrl(slack_penalty=1e3)
    _, b_paper = soft.constraints(xs, xd)
    tick = soft._evaluate(xs, xd, qp=True)  # the QP's rows, as solve() sees them
    b, h = tick.b.copy(), tick.h
    lowered = soft.p1 * soft.p2 * ((0.3 + RECOVERY_CLEARANCE) ** 2 - 0.3**2) / 2
    assert h[0] < 0 and b[0] == pytest.approx(b_paper[0] - lowered)
    assert b[1] == pytest.approx(b_paper[1])  # the collision row is untouched
    np.testing.assert_allclose(soft.all_constraints(xs, xd)[1], b_paper)  # reports: the paper's
    b = hard._evaluate(xs, xd, qp=True).b
    assert b[0] >= 1e19  # left out (INF) in a QP that holds its rows hard


@pytest.mark.parametrize('kind', ['paper', 'practical', 'parked'])
def test_a_sheep_robot_inside_the_zone_is_brought_out_and_held(kind):
    base = default_arena()
    (x, y, r) = base.zones[0]
    sc = base.with_(
        sheep=[[x + 0.05, y + 0.02]], dogs=[[x - 1.2, y + 0.5]], duration=20.0, controller=kind
    )
    m = simulate(sc, sc.policy()).metrics
    assert 0.0 < m['recovered_at'] <= sc.recovery_limit
    assert m['success'] and m['breach_time'] is None and not m['collided']


def _trajectory(margins):
    """One sheep on the x axis at the given distances outside a unit zone at the origin."""
    t = np.arange(len(margins)) * 1.0
    sheep = np.array([[[1.0 + d, 0.0]] for d in margins])
    dogs = np.full((len(margins), 1, 2), 5.0)
    return Trajectory(t, sheep, dogs, np.zeros((len(margins) - 1, 1, 2)))


def test_outcome_counts_a_breach_only_after_every_sheep_is_out():
    sc = default_arena().with_(
        zones=[(0.0, 0.0, 1.0)],
        arena=None,
        dog_mode='point',
        sheep_mode='virtual',
        recovery_limit=3.0,
    )
    out = outcome_metrics(sc, _trajectory([-0.2, -0.1, 0.05, 0.1, 0.2]), 0, 0.0)
    assert out['recovered_at'] == 2.0 and out['success'] and out['breach_time'] is None
    back_in = outcome_metrics(sc, _trajectory([-0.2, 0.1, -0.05, 0.1]), 0, 0.0)
    assert back_in['recovered_at'] == 1.0 and not back_in['success']
    assert back_in['breach_time'] == 2.0
    late = outcome_metrics(sc, _trajectory([-0.3, -0.2, -0.1, -0.05, 0.1]), 0, 0.0)
    assert late['recovered_at'] == 4.0 and not late['success']  # out after the limit
    never = outcome_metrics(sc, _trajectory([-0.3, -0.2]), 0, 0.0)
    assert never['recovered_at'] is None and not never['success']
    clean = outcome_metrics(sc, _trajectory([0.3, 0.2, 0.25]), 0, 0.0)
    assert clean['recovered_at'] == 0.0 and clean['success']
