"""The practical controller: speed limits, collision rows, and runs the paper's QP loses."""

import numpy as np
import pytest

from herding_ros import SheepModel
from herding_ros.control.practical import PracticalSettings, guard_points
from herding_ros.sim.simulation import SheepIntegrator, simulate
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed

CAP = 2.0
RUN_2V2 = 7  # two-zones 2 v 2 run whose seed is 2958500352 (README replay)


class _Recording:
    """Wraps a policy and keeps what it asked for, before the simulator caps anything."""

    def __init__(self, policy) -> None:
        self.policy, self.asked = policy, []

    def __call__(self, sheep_xy, dog_xy):
        out = self.policy(sheep_xy, dog_xy)
        self.asked.append(np.array(out.u, dtype=float))
        return out


def _runs(controller, family, n, m, seeds, cap=CAP):
    cfg = load_config()
    cfg['dog_max_speed'] = cap
    ctrl, integ, out = None, SheepIntegrator(SheepModel(), n, m), []
    for r in seeds:
        sc = random_scenario(family, n, m, run_seed(0, n, m, r), cfg, controller=controller)
        if ctrl is None and controller != 'parked':
            ctrl = sc.build_controller()
        policy = _Recording(sc.policy(ctrl))
        traj = simulate(sc, policy, integ)
        traj.asked = np.array(policy.asked)
        out.append((sc, traj))
    return out


@pytest.fixture(scope='module')
def adversarial_10v2():
    seeds = range(10)
    return _runs('practical', 'adversarial', 10, 2, seeds), _runs(
        'paper', 'adversarial', 10, 2, seeds
    )


def test_speed_limit_is_never_exceeded(adversarial_10v2):
    """The controller itself asks for no more than the cap (the simulator's cap is a backstop).

    The paper's controller, on the same runs, asks for far more: the check can fail.
    """
    practical, paper = adversarial_10v2
    for sc, tr in practical:
        asked = np.linalg.norm(tr.asked, axis=-1)
        assert asked.max() <= CAP * (1 + 1e-6), sc.name
    assert max(np.linalg.norm(tr.asked, axis=-1).max() for _, tr in paper) > 2 * CAP


def test_collision_rows_hold_to_tolerance(adversarial_10v2):
    practical, _ = adversarial_10v2
    for sc, tr in practical:
        d = np.linalg.norm(tr.sheep[:, :, None] - tr.dogs[:, None], axis=-1)
        assert d.min() >= sc.r_s - 0.01, sc.name


def test_practical_defends_runs_the_paper_controller_loses(adversarial_10v2):
    practical, paper = adversarial_10v2
    won = [tr.metrics['success'] for _, tr in practical]
    lost_by_paper = [not tr.metrics['success'] for _, tr in paper]
    assert any(lost_by_paper), 'these seeds should include runs the paper controller loses'
    assert all(w for w, lost in zip(won, lost_by_paper) if lost)
    assert sum(won) >= 9


def test_guard_points_sit_between_threat_and_zone():
    settings = PracticalSettings()
    sheep = np.array([[1.5, 0.0], [0.0, 1.2]])
    vel = -sheep  # heading for the zone centre
    pts = guard_points(sheep, vel, [(0.0, 0.0, 0.3)], [], 2, settings)
    for p in pts:
        r = np.linalg.norm(p)
        assert 0.3 + settings.guard_ring - 1e-9 <= r
    # The nearer sheep (0, 1.2) is the worse threat and gets the first guard point.
    assert pts[0][1] > 0 and abs(pts[0][0]) < 1e-9


def _charging_sheep():
    """One sheep running at a slow dog: the dog cannot retreat fast enough to keep clear."""
    from herding_ros.core.barriers import ProtectedZone

    model = SheepModel(k_s=0.3, k_g=1.0, k_d=0.08, r_s=0.15, goal=(3.0, 0.0))
    sheep, dog = np.array([[0.0, 0.0]]), np.array([[0.2, 0.0]])  # sheep runs at +x
    kw = dict(
        zones=[ProtectedZone((-2.0, 2.0), 0.3)],
        collision=True,
        gamma=5.0,
        velocity_box=0.05,
        slack_penalty=1e3,
        compile=False,
    )
    return model, sheep, dog, kw


def test_relaxed_fallback_when_collision_rows_cannot_hold():
    from herding_ros.core.controller import HerdingController

    model, sheep, dog, kw = _charging_sheep()
    strict = HerdingController.of(model, 1, 1, **kw).solve(sheep, dog)
    assert not strict.ok and strict.fallback and np.all(strict.u == 0.0)
    relaxed = HerdingController.of(model, 1, 1, relax_penalty=1e5, **kw).solve(sheep, dog)
    assert relaxed.ok and relaxed.status == 'relaxed' and not relaxed.fallback
    u = relaxed.u[0]
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.05 + 1e-7)
    assert u[0] > 0.049  # retreats from the sheep as fast as allowed
    assert relaxed.max_violation > 0.0  # and says the collision row is not met


def test_practical_controller_relaxes_rather_than_stopping():
    from herding_ros.control.practical import practical_controller

    model, sheep, dog, _ = _charging_sheep()
    ctrl = practical_controller(
        model, 1, 1, [(-2.0, 2.0, 0.3)], [], dog_max_speed=0.07, compile=False
    )
    res = ctrl.solve(sheep, dog)
    assert res.status == 'relaxed' and np.linalg.norm(res.u) > 0.0


def test_core_points_ring_the_zone_nearest_the_flock():
    from herding_ros.control.practical import core_points

    zones = [(0.0, 0.0, 0.3), (2.0, 0.0, 0.4)]
    sheep = np.array([[2.5, 0.1], [2.6, -0.2]])
    pts = core_points(sheep, zones, 5, PracticalSettings(core_radius=0.5))
    assert pts.shape == (5, 2)
    np.testing.assert_allclose(np.linalg.norm(pts - (2.0, 0.0), axis=1), 0.2)
    assert len({tuple(np.round(p, 9)) for p in pts}) == 5  # distinct places


def test_core_points_in_the_first_zone_on_the_flocks_way_to_its_goal():
    """'goal': the first zone the segment flock -> goal crosses, whatever the flock's present
    velocity; a zone beyond the goal is not on the way; none crossed: the nearest."""
    from herding_ros.control.practical import core_points

    zones = [(0.0, 0.0, 0.3), (2.0, 0.0, 0.3), (-2.0, 1.0, 0.3)]
    sheep = np.array([[1.3, 1.0], [1.5, 1.0]])  # nearest: the zone at (2, 0)
    settings = PracticalSettings(core_radius=0.5, core_zone='goal')
    towards_a = np.tile([-1.0, -0.7], (2, 1))
    for goal, centre in (
        ((-1.0, -1.0), (0.0, 0.0)),  # the way crosses (0, 0) first
        ((-3.0, 1.0), (-2.0, 1.0)),  # straight along y = 1 to the third
        ((-1.0, 1.0), (2.0, 0.0)),  # the third lies beyond the goal
        ((1.4, 3.0), (2.0, 0.0)),
    ):  # crosses none: the nearest
        pts = core_points(sheep, zones, 3, settings, towards_a, goal)
        np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), 0.15)


def test_core_points_in_the_zone_reached_first_and_shifted_towards_the_flock():
    from herding_ros.control.practical import core_points

    zones = [(0.0, 0.0, 0.3), (2.0, 0.0, 0.3)]  # B nearer, but the flock heads for A
    sheep = np.array([[1.3, 1.0], [1.5, 1.0]])
    vel = np.tile([-1.0, -0.7], (2, 1))
    near = core_points(sheep, zones, 3, PracticalSettings(core_radius=0.5))
    np.testing.assert_allclose(np.linalg.norm(near - (2.0, 0.0), axis=1), 0.15)
    first = core_points(sheep, zones, 3, PracticalSettings(core_radius=0.5, core_zone='first'), vel)
    np.testing.assert_allclose(np.linalg.norm(first - (0.0, 0.0), axis=1), 0.15)
    # Heading for neither zone (or standing still): the nearest one.
    for v in (np.tile([1.0, 1.0], (2, 1)), np.zeros((2, 2))):
        away = core_points(
            sheep, zones, 3, PracticalSettings(core_radius=0.5, core_zone='first'), v
        )
        np.testing.assert_allclose(away, near)
    shifted = core_points(sheep, zones, 3, PracticalSettings(core_radius=0.5, core_shift=1.0))
    towards = sheep.mean(axis=0) - (2.0, 0.0)
    centre = (2.0, 0.0) + 0.3 * towards / np.linalg.norm(towards)
    np.testing.assert_allclose(np.linalg.norm(shifted - centre, axis=1), 0.15)
    with pytest.raises(ValueError, match='core_zone must be one of first, goal, nearest'):
        PracticalSettings(core_zone='closest')
    with pytest.raises(ValueError, match='core_shift'):
        PracticalSettings.from_dict({'core_shift': float('nan')})


def test_collision_only_fallback_when_the_relaxed_qp_fails_too(monkeypatch):
    """Stage 2 of the fallback: herding rows left out, collision and speed rows kept."""
    from herding_ros.core.barriers import ProtectedZone
    from herding_ros.core.controller import HerdingController
    from herding_ros.core.qp import QPOutcome

    model = SheepModel(goal=(0.0, 0.0))
    ctrl = HerdingController.of(
        model,
        1,
        1,
        zones=[ProtectedZone((0.0, 0.0), 0.3)],
        collision=True,
        gamma=5.0,
        dog_max_speed=1.0,
        slack_penalty=1e3,
        relax_penalty=1e5,
        compile=False,
    )
    sheep, dog = np.array([[0.5, 0.0]]), np.array([[3.0, 2.0]])  # dog far away
    failed = QPOutcome(np.zeros(2), np.zeros(0), 'max_iter', True, 100, True)
    monkeypatch.setattr(ctrl._qp, 'solve', lambda A, b, u=None: failed)
    real = ctrl._relaxed_qp.solve
    calls = []

    def relaxed(A, b, u=None):
        calls.append(b.copy())
        return failed if len(calls) == 1 else real(A, b, u)

    monkeypatch.setattr(ctrl._relaxed_qp, 'solve', relaxed)
    u_nom = np.array([[-0.5, 0.3]])
    res = ctrl.solve(sheep, dog, u_nominal=u_nom)
    assert res.status == 'collision_only' and res.ok
    assert np.all(calls[1][:1] >= 1e19)  # the herding row was left out
    np.testing.assert_allclose(res.u, u_nom, atol=1e-6)  # nothing else binds: the nominal


@pytest.mark.parametrize('core_zone,defended', [('first', True), ('nearest', False)])
def test_core_ring_follows_the_zone_the_flock_heads_for(core_zone, defended):
    """Two-zones, 2 v 2 (README replay): held off zone A, the flock runs for its goal zone B.

    With the ring in the zone the flock reaches first the dogs are there before it; with the
    ring in the nearest zone they stay behind the flock and B is breached.
    """
    cfg = load_config()
    cfg['dog_max_speed'] = CAP
    cfg['practical'] = {'core_zone': core_zone}
    sc = random_scenario('two-zones', 2, 2, run_seed(0, 2, 2, RUN_2V2), cfg, controller='practical')
    tr = simulate(sc, sc.policy(), SheepIntegrator(SheepModel(), 2, 2))
    assert tr.metrics['success'] is defended
