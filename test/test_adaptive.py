"""Adaptive control and the model-error study: learn the sheep while defending."""

import csv
import math

import numpy as np
import pytest

from herding_ros import SheepModel
from herding_ros.control.adaptive import TRUST, AdaptivePolicy, trusted
from herding_ros.control.registry import ControlSpec, make_policy
from herding_ros.core.row_modifiers import VelocityErrorMargin, ZoneMargins
from herding_ros.sim.simulation import sheep_step
from herding_ros.study.config import load_config
from herding_ros.study.families import MODELS, random_scenario, run_seed, true_model
from herding_ros.study.montecarlo import main as montecarlo
from herding_ros.study.tasks import Task, believed_and_true

NOMINAL = SheepModel()
TRUE = SheepModel(
    k_s=NOMINAL.k_s * 1.3,
    k_g=NOMINAL.k_g * 0.75,
    k_d=NOMINAL.k_d * 1.4,
    r_s=NOMINAL.r_s,
    goal=(0.0, 0.0),
)


def _spec(**kw) -> ControlSpec:
    return ControlSpec(
        controller='practical', dog_max_speed=1.0, zones=[(0.0, 0.0, 0.3)], goal=(0.0, 0.0), **kw
    )


def _state():
    sheep = np.array([[1.2, 0.1], [1.3, -0.15], [1.4, 0.2]])
    dogs = np.array([[0.6, 0.6], [0.6, -0.6]])
    return sheep, dogs


def test_adaptive_is_refused_by_kinds_that_cannot_adapt():
    with pytest.raises(ValueError, match="adaptive: controller 'paper' cannot adapt"):
        ControlSpec(controller='paper', adaptive=True)
    with pytest.raises(ValueError, match='adaptive must be true or false'):
        _spec(adaptive='yes')
    with pytest.raises(ValueError, match='adaptive_margin'):
        _spec(adaptive=True, adaptive_margin=-1.0)
    for bad in (-0.1, float('nan'), 11.0, 'short'):
        with pytest.raises(ValueError, match='adaptive_window'):
            _spec(adaptive=True, adaptive_window=bad)
        with pytest.raises(ValueError, match='adaptive_collision_margin'):
            _spec(adaptive=True, collision=True, adaptive_collision_margin=bad)
        with pytest.raises(ValueError, match='adaptive_zone_stds'):
            _spec(adaptive=True, adaptive_zone_stds=bad)


def _near_state():
    """Two pairs within one radius of contact clearance (0.2 and 0.25 m apart), the rest
    beyond it."""
    sheep = np.array([[1.2, 0.1], [1.3, -0.15], [1.4, 0.2]])
    dogs = np.array([[1.0, 0.1], [1.3, -0.4]])
    return sheep, dogs


def _margin_and_fade(sheep, dogs, controller, margin):
    """Per row: the margin m and its fade phi = clip(1 - (clearance - min(m / gamma, R)) / R)."""
    radius, gamma = controller.collision_barrier.radius, controller.gamma
    dist = np.linalg.norm(sheep[:, None] - dogs[None], axis=-1).reshape(-1)
    margin = np.broadcast_to(np.asarray(margin, float), dist.shape)
    grown = np.minimum(margin / gamma, radius)
    return dist, margin, np.clip(1.0 - (dist - radius - grown) / radius, 0.0, 1.0)


def _collision_b(controller, sheep, dogs):
    A, b = controller.all_constraints(sheep, dogs)
    return b[controller.rows.slices['collision']]


def _sigma_along(sheep, dogs, cov):
    z = sheep[:, None, :] - dogs[None, :, :]
    unit = z / np.linalg.norm(z, axis=-1, keepdims=True)
    return np.sqrt(np.einsum('ika,iab,ikb->ik', unit, cov, unit)).reshape(-1)


def _error_rows(controller) -> VelocityErrorMargin:
    """Give the controller's run a VelocityErrorMargin (c = 2) and return it."""
    error = VelocityErrorMargin(2.0)
    controller.use([error])
    return error


def test_the_collision_rows_give_up_c_sigma_along_each_pair_near_contact():
    """Row (i, k) loses 0.5 m phi of b (distance form): m = min(c sigma_ik, gamma R), sigma_ik
    the sheep's velocity std along its line to dog k, phi = 1 up to a clearance of m / gamma,
    falling to 0 over one radius; c = 0 and the other rows untouched."""
    sheep, dogs = _near_state()
    for c in (0.0, 0.5, 2.0, 10.0):
        policy = make_policy(
            _spec(adaptive=True, collision=True, adaptive_collision_margin=c), sheep, dogs
        )
        controller = policy.controller
        exact = controller.all_constraints(sheep, dogs)[1].copy()
        policy(sheep, dogs)
        error = controller.find(VelocityErrorMargin)
        (cov, residual), confidence = error.error, error.confidence
        assert confidence == c and cov.shape == (3, 2, 2) and residual is None  # first tick
        assert np.diagonal(cov, axis1=1, axis2=2).max() > 0
        b = controller.all_constraints(sheep, dogs)[1]
        sl = controller.rows.slices['collision']
        gamma, radius = controller.gamma, controller.collision_barrier.radius
        m = np.minimum(c * _sigma_along(sheep, dogs, cov), gamma * radius)
        dist, m, fade = _margin_and_fade(sheep, dogs, controller, m)
        assert (fade[dist >= 3 * radius] == 0).all() and (dist >= 3 * radius).sum() >= 1
        expected = 0.5 * m * fade
        assert exact[sl] - b[sl] == pytest.approx(expected, abs=1e-12)
        assert (c == 0) == (expected.max() == 0)
        others = np.ones(len(b), dtype=bool)  # zones widen by their own margin
        for label, rows in controller.rows.slices.items():
            others[rows] &= label not in ('collision',) and not label.startswith('zone')
        assert others.any() and np.array_equal(b[others], exact[others])
        assert controller.collision_barrier.radius == radius  # the radius itself stays
        assert error.extra(controller, sheep, dogs) == pytest.approx(2 * expected)


def test_the_robust_rows_keep_the_true_sheep_out_of_contact():
    """A command on a tightened row's boundary keeps hd >= -alpha(h), alpha(h) = gamma h +
    m (1 - phi(h)) (class K: zero at contact), when the true sheep comes m faster at the dog
    than the model says; the exact row's boundary command does not, where phi > 0."""
    sheep, dogs = _near_state()
    controller = make_policy(_spec(collision=True), sheep, dogs).controller
    sl = controller.rows.slices['collision']
    exact_A, exact_b = (a[sl].copy() for a in controller.all_constraints(sheep, dogs))
    cov = np.tile(np.eye(2) * 0.04, (3, 1, 1))  # 0.2 m/s each way
    _error_rows(controller).update(cov)
    A, b = (a[sl] for a in controller.all_constraints(sheep, dogs))
    radius, gamma = controller.collision_barrier.radius, controller.gamma
    dist, m, fade = _margin_and_fade(sheep, dogs, controller, 0.4)
    v_model = controller.model.velocity(sheep, dogs)
    broken = 0
    for row, (i, k) in enumerate((i, k) for i in range(3) for k in range(2)):
        unit = (sheep[i] - dogs[k]) / dist[row]
        v_true = v_model[i] - m[row] * unit  # m straight at the dog
        alpha = gamma * (dist[row] - radius) + m[row] * (1.0 - fade[row])
        for rows_A, rows_b, robust in ((A, b, True), (exact_A, exact_b, False)):
            a = rows_A[row, 2 * k : 2 * k + 2]
            u_k = rows_b[row] * a / (a @ a)  # on the row's boundary
            hd_true = unit @ (v_true - u_k)
            if robust:
                assert hd_true >= -alpha - 1e-9, (i, k)
            elif fade[row] > 0:
                broken += hd_true < -alpha - 1e-6
    assert broken == (fade > 0).sum() >= 2


def test_a_well_known_sheep_keeps_its_rows_while_a_poorly_known_one_gives_up_its_own():
    """Per pair, not the flock's worst sheep on every row (a radius grown for all did)."""
    sheep, dogs = _near_state()
    sheep[0] = [1.2, -0.35]  # sheep 0 next to dog 1 too
    controller = make_policy(_spec(collision=True), sheep, dogs).controller
    exact = _collision_b(controller, sheep, dogs).copy()
    cov = np.zeros((3, 2, 2))
    cov[1] = np.diag([0.04, 0.01])  # sheep 1 only: 0.2 m/s in x, 0.1 m/s in y
    _error_rows(controller).update(cov)
    shift = (exact - _collision_b(controller, sheep, dogs)).reshape(3, 2)
    assert np.array_equal(shift[[0, 2]], np.zeros((2, 2)))
    m = 2.0 * _sigma_along(sheep, dogs, cov)
    _, m, fade = _margin_and_fade(sheep, dogs, controller, m)
    assert shift[1] == pytest.approx((0.5 * m * fade).reshape(3, 2)[1])
    assert shift[1, 1] > 0


def test_the_squared_form_scales_the_tightening_by_the_pair_distance():
    """hd of |z|^2 - R^2 is off by 2 z . e: b loses |z| m phi."""
    sheep, dogs = _near_state()
    spec = _spec(collision=True, practical={'collision_form': 'squared'})
    controller = make_policy(spec, sheep, dogs).controller
    assert controller.collision_barrier.form == 'squared'
    exact = _collision_b(controller, sheep, dogs).copy()
    cov = np.tile(np.eye(2) * 0.01, (3, 1, 1))  # 0.1 m/s each way
    _error_rows(controller).update(cov)
    dist, m, fade = _margin_and_fade(sheep, dogs, controller, 0.2)
    assert exact - _collision_b(controller, sheep, dogs) == pytest.approx(dist * m * fade)


def test_an_observed_residual_towards_a_dog_is_given_up_and_one_away_is_not():
    """The disturbance observer: a sheep seen closing on a dog faster than modelled costs
    its rows that speed on top of the spread (faded the same way); one fleeing faster
    costs nothing."""
    sheep, dogs = _near_state()
    controller = make_policy(_spec(collision=True), sheep, dogs).controller
    exact = _collision_b(controller, sheep, dogs).copy()
    unit = (sheep[1] - dogs[1]) / np.linalg.norm(sheep[1] - dogs[1])
    cov = np.zeros((3, 2, 2))
    error = _error_rows(controller)
    for sign, costs in ((-1.0, True), (1.0, False)):
        residual = np.zeros((3, 2))
        residual[1] = sign * 0.5 * unit  # 0.5 m/s at / away from dog 1
        error.update(cov, residual)
        shift = exact - _collision_b(controller, sheep, dogs)
        toward = np.maximum(
            -np.einsum(
                'ika,ia->ik',
                (sheep[:, None] - dogs[None])
                / np.linalg.norm(sheep[:, None] - dogs[None], axis=-1, keepdims=True),
                residual,
            ),
            0.0,
        )
        _, m, fade = _margin_and_fade(sheep, dogs, controller, toward.reshape(-1))
        assert shift == pytest.approx(0.5 * m * fade)
        assert (shift[3] == pytest.approx(0.25)) == costs  # row (1, 1): 0.5 m/s, phi = 1
    with pytest.raises(ValueError, match='residual must be 3 finite'):
        error.update(cov, np.zeros((2, 2)))


def test_the_policy_observes_the_models_velocity_error_over_each_tick():
    """Residual = displacement per tick minus the mean of the model's velocity at the
    tick's two ends, with the model the controller used over that tick."""
    sheep, dogs = _near_state()
    policy = make_policy(_spec(adaptive=True, collision=True), sheep, dogs)
    policy(sheep, dogs)
    model, dt = policy.controller.model, policy.dt
    moved = sheep + np.array([[0.01, 0.0], [0.0, -0.02], [0.0, 0.0]])
    policy(moved, dogs)
    expected = (moved - sheep) / dt - 0.5 * (
        model.velocity(sheep, dogs) + model.velocity(moved, dogs)
    )
    assert policy.controller.find(VelocityErrorMargin).error[1] == pytest.approx(expected)


def test_the_next_run_on_a_reused_controller_starts_without_the_estimate():
    sheep, dogs = _state()
    spec = _spec(adaptive=True, collision=True)
    policy = make_policy(spec, sheep, dogs)
    policy(sheep, dogs)
    assert policy.controller.find(VelocityErrorMargin).error is not None
    assert policy.controller.find(ZoneMargins).margins is not None
    again = make_policy(_spec(collision=True), sheep, dogs, controller=policy.controller)
    assert again.controller.find(VelocityErrorMargin) is None
    assert again.controller.find(ZoneMargins) is None


def test_a_bad_velocity_error_is_refused_by_name():
    sheep, dogs = _state()
    controller = make_policy(_spec(collision=True), sheep, dogs).controller
    error = _error_rows(controller)
    error.update(np.zeros((2, 2, 2)))  # two sheep's, for rows of three
    with pytest.raises(ValueError, match='covariance is for 2 sheep, the rows for 3'):
        controller.solve(sheep, dogs)
    with pytest.raises(ValueError, match='covariance must be finite 2 x 2'):
        error.update(np.full((3, 2, 2), np.nan))
    with pytest.raises(ValueError, match='confidence'):
        VelocityErrorMargin(-1.0)


def test_the_velocity_window_is_the_adaptive_window_in_ticks():
    """0.2 s at 50 Hz is 11 frames (the default); 0.08 s is 5, the shortest fit kept."""
    sheep, dogs = _state()
    for window, rate, frames in (
        (0.2, 50.0, 11),
        (0.08, 50.0, 5),
        (0.0, 50.0, 5),
        (0.2, 100.0, 21),
    ):
        policy = make_policy(
            _spec(adaptive=True, adaptive_window=window, control_rate=rate), sheep, dogs
        )
        assert policy.estimator.frames == frames


def test_trusted_keeps_each_gain_within_the_trust_factor():
    wild = SheepModel(
        k_s=NOMINAL.k_s * 100, k_g=0.0, k_d=NOMINAL.k_d, r_s=NOMINAL.r_s, goal=(3.0, 1.0)
    )
    t = trusted(wild, NOMINAL)
    assert t.k_s == pytest.approx(NOMINAL.k_s * TRUST)
    assert t.k_g == pytest.approx(NOMINAL.k_g / TRUST)
    assert t.k_d == NOMINAL.k_d and t.goal == (3.0, 1.0)


@pytest.mark.parametrize('stds', [0.0, 2.0])
def test_the_controller_learns_the_true_gains_and_the_margin_shrinks(stds):
    """A flock following TRUE, the policy told the nominal model: k_G and k_S move from the
    nominal values to the truth, and the zone margin (the model's spread and its observed
    error towards the zone) falls as the data come in."""
    sheep, dogs = _state()
    spec = _spec(adaptive=True, adaptive_zone_stds=stds)
    policy = make_policy(spec, sheep, dogs)
    assert isinstance(policy, AdaptivePolicy)
    margins = []
    ctrl = policy.controller
    dt = 1.0 / spec.control_rate
    for _ in range(150):  # 3 s at 50 Hz
        out = policy(sheep, dogs)
        margins.append(policy.margin)
        u = np.asarray(out.u)
        for _ in range(10):
            sheep = sheep_step(TRUE, sheep, dogs, u, dt / 10)
            dogs = dogs + u * dt / 10
    m = ctrl.model
    assert m.k_g == pytest.approx(TRUE.k_g, rel=0.05)
    assert abs(m.k_g - TRUE.k_g) < 0.2 * abs(NOMINAL.k_g - TRUE.k_g)
    assert (margins[0] == 0.0) == (stds == 0.0)  # no residual before the second tick
    assert np.mean(margins[-20:]) < 0.5 * max(margins[:20])
    # The discs stay the practical ones; each sheep's rows carry its own margin.
    assert ctrl.zones[0].radius == pytest.approx(0.3 + spec.settings.zone_margin)
    assert ctrl.find(ZoneMargins).margins.max() == policy.margin


@pytest.mark.parametrize('stds', [0.0, 0.01, 1.5])
def test_the_zone_margin_is_the_error_towards_each_zone_capped(stds):
    """Sheep i's margin for a zone: adaptive_margin x (c sigma_i along its line to the
    zone's centre + its residual's part towards that centre; none of a residual away
    from it), at most half the zone's radius; c = adaptive_zone_stds."""
    sheep, dogs = _state()
    for seconds in (0.02, 0.05, 100.0):
        policy = make_policy(
            _spec(adaptive=True, collision=True, adaptive_margin=seconds, adaptive_zone_stds=stds),
            sheep,
            dogs,
        )
        ctrl = policy.controller
        policy(sheep, dogs)
        assert ctrl.find(ZoneMargins).margins.any() == (
            stds > 0
        )  # no residual yet: the spread alone
        moved = sheep + np.array([[-0.05, 0.0], [0.0, 0.0], [0.004, 0.0]])  # 0: in, fast
        policy(moved, dogs)
        cov, residual = ctrl.find(VelocityErrorMargin).error
        inwards = -moved / np.linalg.norm(moved, axis=1, keepdims=True)
        sigma = np.sqrt(np.einsum('ia,iab,ib->i', inwards, cov, inwards))
        closing = np.sum(inwards * residual, axis=1)
        radius = ctrl.zones[0].radius
        expected = np.minimum(seconds * (stds * sigma + np.maximum(closing, 0.0)), 0.5 * radius)
        assert ctrl.find(ZoneMargins).margins[0] == pytest.approx(expected, abs=1e-12)
        assert (closing > 0).any() and (closing < 0).any()
        assert (expected == 0.5 * radius).any() == (seconds == 100.0)


def test_observe_from_outside_replaces_the_tick_clock():
    sheep, dogs = _state()
    policy = make_policy(_spec(adaptive=True), sheep, dogs)
    for k in range(30):
        assert policy.observe(0.01 * k, sheep + 0.001 * k, dogs)
    before = policy.estimator.samples
    policy(sheep, dogs)  # does not feed the estimator again
    assert policy.estimator.samples == before
    assert not policy.observe(0.0, sheep, dogs)  # an old stamp is refused


def test_true_model_draws_within_the_bounds_and_is_the_same_for_every_variant():
    config = load_config(['experiments/speed_limited.yaml'], ['model_error=0.5'], 'transit')
    rows = []
    for r in range(40):
        seed = run_seed(0, 4, 2, r)
        truths = [
            believed_and_true(Task('transit', 'practical', 4, 2, True, r, seed, model), config)
            for model in MODELS
        ]
        sims = [t[1] for t in truths]
        assert all(s.to_dict() == sims[0].to_dict() for s in sims)  # one flock per run
        beliefs = {model: t[0] for model, t in zip(MODELS, truths)}
        nominal = random_scenario('transit', 4, 2, seed, config).model
        assert beliefs['known'].model == sims[0].model and not beliefs['known'].adaptive
        assert beliefs['nominal'].model == nominal and not beliefs['nominal'].adaptive
        assert beliefs['adaptive'].model == nominal and beliefs['adaptive'].adaptive
        assert np.allclose(beliefs['nominal'].sheep, sims[0].sheep)  # same layout
        rows.append(sims[0])
    for name in ('k_s', 'k_g', 'k_d'):
        ratio = np.array([getattr(s, name) / getattr(NOMINAL, name) for s in rows])
        assert ratio.min() >= 1 / 1.5 - 1e-12 and ratio.max() <= 1.5 + 1e-12
        assert ratio.min() < 0.85 and ratio.max() > 1.15  # really spread
    r_s = np.array([s.r_s / NOMINAL.r_s for s in rows])
    assert r_s.min() >= 0.75 - 1e-12 and r_s.max() <= 1.25 + 1e-12
    off = np.array(
        [
            math.dist(s.goal, random_scenario('transit', 4, 2, run_seed(0, 4, 2, i), config).goal)
            for i, s in enumerate(rows)
        ]
    )
    assert off.max() <= 0.5 * 0.3 + 1e-12 and off.max() > 0.05


def test_without_model_error_every_variant_meets_the_nominal_flock():
    config = load_config(['experiments/speed_limited.yaml'], [], 'transit')
    seed = run_seed(0, 4, 2, 3)
    nominal = random_scenario('transit', 4, 2, seed, config).model
    for model in MODELS:
        belief, truth = believed_and_true(
            Task('transit', 'practical', 4, 2, True, 3, seed, model), config
        )
        assert truth.model == nominal == belief.model
    assert true_model(truth, 0.3, seed).model != nominal


def _study(tmp_path, *extra):
    out = tmp_path / 'study'
    code = montecarlo(
        [
            '--sheep',
            '2',
            '--dogs',
            '2',
            '--runs',
            '3',
            '--collision',
            'on',
            '--controller',
            'practical',
            '--scenario',
            'transit',
            '--config',
            'experiments/speed_limited.yaml',
            '--out',
            str(out),
            '--no-progress',
            *extra,
        ]
    )
    return code, out


def test_model_error_study_writes_the_model_column_and_the_variants_side_by_side(tmp_path):
    code, out = _study(tmp_path, '--model-error', '0.5')
    assert code == 0
    with open(out / 'results.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert [r['model'] for r in rows] == ['known'] * 3 + ['nominal'] * 3 + ['adaptive'] * 3
    assert len({r['seed'] for r in rows}) == 3
    tables = (out / 'tables.md').read_text()
    assert 'practical / practical-nominal / practical-adaptive' in tables


def test_without_model_error_the_study_runs_the_known_model_only(tmp_path):
    code, out = _study(tmp_path)
    with open(out / 'results.csv') as fh:
        assert {r['model'] for r in csv.DictReader(fh)} == {'known'}


def test_a_configured_adaptive_controller_is_not_dropped_by_the_known_variant():
    config = load_config(['experiments/speed_limited.yaml'], ['adaptive=true'], 'transit')
    task = Task('transit', 'practical', 2, 2, True, 0, run_seed(0, 2, 2, 0))
    belief, _ = believed_and_true(task, config)
    assert belief.adaptive


@pytest.mark.parametrize(
    'args, match',
    [
        (['--model-error', '-0.1'], '--model-error'),
        (['--model-error', '2'], '--model-error'),
        (['--model-error', 'nan'], '--model-error'),
        (['--model', 'guess'], '--model'),
        (['--set', 'model_error=3'], 'model_error'),
        (['--controller', 'paper', '--model', 'adaptive'], 'cannot adapt'),
    ],
)
def test_bad_model_error_arguments_exit_2_naming_them(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit) as exc:
        _study(tmp_path, *args)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


def test_the_estimator_knows_the_sheep_robots_speed_cap():
    sheep, dogs = _state()
    for cap in (None, 0.3):
        policy = make_policy(_spec(adaptive=True, sheep_max_speed=cap), sheep, dogs)
        assert policy.estimator.max_speed == cap
