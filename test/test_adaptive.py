"""Adaptive control and the model-error study: learn the sheep while defending."""

import csv
import math

import numpy as np
import pytest

from herding_ros import SheepModel
from herding_ros.control.adaptive import TRUST, AdaptivePolicy, trusted, velocity_std
from herding_ros.control.registry import ControlSpec, make_policy
from herding_ros.sim.simulation import sheep_step
from herding_ros.study.config import load_config
from herding_ros.study.families import MODELS, random_scenario, run_seed, true_model
from herding_ros.study.montecarlo import main as montecarlo
from herding_ros.study.tasks import Task, believed_and_true

NOMINAL = SheepModel()
TRUE = SheepModel(k_s=NOMINAL.k_s * 1.3, k_g=NOMINAL.k_g * 0.75, k_d=NOMINAL.k_d * 1.4,
                  r_s=NOMINAL.r_s, goal=(0.0, 0.0))


def _spec(**kw) -> ControlSpec:
    return ControlSpec(controller='practical', dog_max_speed=1.0, zones=[(0.0, 0.0, 0.3)],
                       goal=(0.0, 0.0), **kw)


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


def test_the_collision_radius_grows_by_the_collision_margin_times_sigma_over_gamma():
    """c sigma / gamma on top of the radius, capped at doubling it; c = 0 keeps it."""
    sheep, dogs = _state()
    grown = {}
    for c in (0.0, 0.01, 0.02, 10.0):
        policy = make_policy(_spec(adaptive=True, collision=True, adaptive_collision_margin=c),
                             sheep, dogs)
        radius = policy.controller.collision_barrier.radius
        policy(sheep, dogs)
        sigma = velocity_std(policy.estimator, sheep, dogs)
        assert sigma > 0
        grown[c] = policy.controller.collision_barrier.radius - radius
        assert grown[c] == pytest.approx(min(c * sigma / policy.controller.gamma, radius))
    assert grown[0.0] == 0.0 and 0 < grown[0.01] < grown[0.02] <= grown[10.0]


def test_the_velocity_window_is_the_adaptive_window_in_ticks():
    """0.2 s at 50 Hz is 11 frames (the default); 0.08 s is 5, the shortest fit kept."""
    sheep, dogs = _state()
    for window, rate, frames in ((0.2, 50.0, 11), (0.08, 50.0, 5), (0.0, 50.0, 5),
                                 (0.2, 100.0, 21)):
        policy = make_policy(_spec(adaptive=True, adaptive_window=window, control_rate=rate),
                             sheep, dogs)
        assert policy.estimator.window == frames


def test_trusted_keeps_each_gain_within_the_trust_factor():
    wild = SheepModel(k_s=NOMINAL.k_s * 100, k_g=0.0, k_d=NOMINAL.k_d, r_s=NOMINAL.r_s,
                      goal=(3.0, 1.0))
    t = trusted(wild, NOMINAL)
    assert t.k_s == pytest.approx(NOMINAL.k_s * TRUST)
    assert t.k_g == pytest.approx(NOMINAL.k_g / TRUST)
    assert t.k_d == NOMINAL.k_d and t.goal == (3.0, 1.0)


def test_the_controller_learns_the_true_gains_and_the_margin_shrinks():
    """A flock following TRUE, the policy told the nominal model: k_G and k_S move from the
    nominal values to the truth, and the uncertainty margin falls as the data come in."""
    sheep, dogs = _state()
    spec = _spec(adaptive=True)
    policy = make_policy(spec, sheep, dogs)
    assert isinstance(policy, AdaptivePolicy)
    margins = []
    ctrl = policy.controller
    dt = 1.0 / spec.control_rate
    for _ in range(150):                                   # 3 s at 50 Hz
        out = policy(sheep, dogs)
        margins.append(policy.margin)
        u = np.asarray(out.u)
        for _ in range(10):
            sheep = sheep_step(TRUE, sheep, dogs, u, dt / 10)
            dogs = dogs + u * dt / 10
    m = ctrl.model
    assert m.k_g == pytest.approx(TRUE.k_g, rel=0.05)
    assert abs(m.k_g - TRUE.k_g) < 0.2 * abs(NOMINAL.k_g - TRUE.k_g)
    assert margins[-1] < 0.5 * margins[0]
    # The barrier discs are the practical ones widened by the last margin.
    base = 0.3 + spec.settings.zone_margin
    assert ctrl.zones[0].radius == pytest.approx(base + min(margins[-1], 0.5 * base))


def test_observe_from_outside_replaces_the_tick_clock():
    sheep, dogs = _state()
    policy = make_policy(_spec(adaptive=True), sheep, dogs)
    for k in range(30):
        assert policy.observe(0.01 * k, sheep + 0.001 * k, dogs)
    before = policy.estimator.samples
    policy(sheep, dogs)                        # does not feed the estimator again
    assert policy.estimator.samples == before
    assert not policy.observe(0.0, sheep, dogs)           # an old stamp is refused


def test_true_model_draws_within_the_bounds_and_is_the_same_for_every_variant():
    config = load_config(['experiments/speed_limited.yaml'], ['model_error=0.5'], 'transit')
    rows = []
    for r in range(40):
        seed = run_seed(0, 4, 2, r)
        truths = [believed_and_true(Task('transit', 'practical', 4, 2, True, r, seed, model),
                                    config) for model in MODELS]
        sims = [t[1] for t in truths]
        assert all(s.to_dict() == sims[0].to_dict() for s in sims)   # one flock per run
        beliefs = {model: t[0] for model, t in zip(MODELS, truths)}
        nominal = random_scenario('transit', 4, 2, seed, config).model
        assert beliefs['known'].model == sims[0].model and not beliefs['known'].adaptive
        assert beliefs['nominal'].model == nominal and not beliefs['nominal'].adaptive
        assert beliefs['adaptive'].model == nominal and beliefs['adaptive'].adaptive
        assert np.allclose(beliefs['nominal'].sheep, sims[0].sheep)   # same layout
        rows.append(sims[0])
    for name in ('k_s', 'k_g', 'k_d'):
        ratio = np.array([getattr(s, name) / getattr(NOMINAL, name) for s in rows])
        assert ratio.min() >= 1 / 1.5 - 1e-12 and ratio.max() <= 1.5 + 1e-12
        assert ratio.min() < 0.85 and ratio.max() > 1.15          # really spread
    r_s = np.array([s.r_s / NOMINAL.r_s for s in rows])
    assert r_s.min() >= 0.75 - 1e-12 and r_s.max() <= 1.25 + 1e-12
    off = np.array([math.dist(s.goal, random_scenario('transit', 4, 2, run_seed(0, 4, 2, i),
                                                      config).goal)
                    for i, s in enumerate(rows)])
    assert off.max() <= 0.5 * 0.3 + 1e-12 and off.max() > 0.05


def test_without_model_error_every_variant_meets_the_nominal_flock():
    config = load_config(['experiments/speed_limited.yaml'], [], 'transit')
    seed = run_seed(0, 4, 2, 3)
    nominal = random_scenario('transit', 4, 2, seed, config).model
    for model in MODELS:
        belief, truth = believed_and_true(Task('transit', 'practical', 4, 2, True, 3, seed, model),
                                          config)
        assert truth.model == nominal == belief.model
    assert true_model(truth, 0.3, seed).model != nominal


def _study(tmp_path, *extra):
    out = tmp_path / 'study'
    code = montecarlo(['--sheep', '2', '--dogs', '2', '--runs', '3', '--collision', 'on',
                       '--controller', 'practical', '--scenario', 'transit', '--config',
                       'experiments/speed_limited.yaml', '--out', str(out), '--no-progress',
                       *extra])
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


@pytest.mark.parametrize('args, match', [
    (['--model-error', '-0.1'], '--model-error'), (['--model-error', '2'], '--model-error'),
    (['--model-error', 'nan'], '--model-error'), (['--model', 'guess'], '--model'),
    (['--set', 'model_error=3'], 'model_error'),
    (['--controller', 'paper', '--model', 'adaptive'], 'cannot adapt'),
])
def test_bad_model_error_arguments_exit_2_naming_them(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit) as exc:
        _study(tmp_path, *args)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err
