"""SheepModelEstimator: exact on clean data, consistent under noise, honest without excitation."""

import numpy as np
import pytest

from herding_ros import SheepModel
from herding_ros.core.estimation import SheepModelEstimator, regressor, theta_of
from herding_ros.core.limits import cap_speed
from herding_ros.sim.simulation import sheep_step

TRUE = SheepModel(k_s=0.4, k_g=0.8, k_d=0.12, r_s=0.18, goal=(0.3, -0.2))


def _flock(
    seed: int,
    seconds: float = 3.0,
    rate: float = 100.0,
    n: int = 4,
    m: int = 2,
    dogs_move: bool = True,
    model: SheepModel = TRUE,
):
    """Poses of a flock following ``model`` while dogs circle it (or stand far away)."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(1.0, 1.8, (n, 2))
    centre = xs.mean(axis=0)
    phase = np.arange(m) * 2 * np.pi / m

    def dogs(t):  # positions and velocities: dogs circle the start
        if not dogs_move:
            return np.full((m, 2), 50.0) + np.arange(m)[:, None], np.zeros((m, 2))
        ang = 0.8 * t + phase
        return (
            centre + 0.6 * np.c_[np.cos(ang), np.sin(ang)],
            0.48 * np.c_[-np.sin(ang), np.cos(ang)],
        )

    out, sub = [], 8
    for k in range(int(seconds * rate)):
        t = k / rate
        out.append((t, xs.copy(), dogs(t)[0]))
        for s in range(sub):  # dogs move continuously between frames
            xd, u = dogs(t + s / (sub * rate))
            xs = sheep_step(model, xs, xd, u, 1.0 / (sub * rate))
    return out


def test_the_regressor_reproduces_the_model():
    rng = np.random.default_rng(0)
    xs, xd = rng.uniform(-1, 1, (5, 2)), rng.uniform(-1, 1, (3, 2))
    np.testing.assert_allclose(
        regressor(xs, xd) @ theta_of(TRUE), TRUE.velocity(xs, xd).ravel(), rtol=1e-10, atol=1e-12
    )


def test_exact_recovery_on_noise_free_data():
    est = SheepModelEstimator(
        4, 2, prior=SheepModel(), prior_std=10.0, noise_std=1e-4, frames=5
    )  # short: little truncation error
    for t, xs, xd in _flock(1):
        est.update(t, xs, xd)
    m = est.model
    for name in ('k_s', 'k_g', 'k_d', 'r_s'):
        assert getattr(m, name) == pytest.approx(getattr(TRUE, name), rel=2e-3), name
    assert np.allclose(m.goal, TRUE.goal, atol=2e-3)
    assert all(est.excitation.determined.values())


def test_two_mm_noise_gains_within_five_percent_after_three_seconds():
    """The estimation target on seeded runs: every gain within 5 % in >= 95 % of runs."""
    ok, errors = 0, []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        est = SheepModelEstimator(4, 2, prior=SheepModel(), noise_std=0.01)
        for t, xs, xd in _flock(seed):
            t_obs = t + rng.uniform(-2e-4, 2e-4)  # irregular stamps
            est.update(
                t_obs, xs + rng.normal(0, 0.002, xs.shape), xd + rng.normal(0, 0.002, xd.shape)
            )
        m = est.model
        err = max(abs(getattr(m, k) / getattr(TRUE, k) - 1) for k in ('k_s', 'k_g', 'k_d'))
        errors.append(err)
        ok += err < 0.05
    assert ok >= 19, sorted(errors)


def test_under_noise_the_gains_are_unbiased_and_their_error_shrinks_with_data():
    """Bias and consistency, 2 mm noise, 12 seeded flocks: the mean error of every gain is
    well inside the spread, and k_G's and k_D's error shrinks as the dogs keep moving (k_S's
    does not: a flock settled at its spacing no longer excites it, the prior spread stays)."""
    rms, mean = {}, {}
    for seconds in (1.0, 4.0):
        errors = []
        for seed in range(12):
            rng = np.random.default_rng(200 + seed)
            est = SheepModelEstimator(4, 2, prior=SheepModel(), noise_std=0.01)
            for t, xs, xd in _flock(seed, seconds=seconds):
                est.update(
                    t, xs + rng.normal(0, 0.002, xs.shape), xd + rng.normal(0, 0.002, xd.shape)
                )
            m = est.model
            errors.append([getattr(m, k) / getattr(TRUE, k) - 1 for k in ('k_s', 'k_g', 'k_d')])
        errors = np.array(errors)
        rms[seconds], mean[seconds] = np.sqrt((errors**2).mean(axis=0)), errors.mean(axis=0)
    assert (np.abs(mean[4.0]) < 0.005).all(), mean[4.0]
    assert (rms[4.0] < 0.02).all(), rms[4.0]
    assert (rms[4.0][1:] < 0.5 * rms[1.0][1:]).all(), (rms[1.0], rms[4.0])


def test_without_excitation_k_d_stays_at_the_prior_and_says_so():
    prior = SheepModel(k_d=0.05)
    est = SheepModelEstimator(3, 2, prior=prior)
    for t, xs, xd in _flock(2, n=3, dogs_move=False):
        est.update(t, xs, xd)
    det = est.excitation.determined
    assert not det['k_d'] and det['k_g']
    assert est.model.k_d == pytest.approx(prior.k_d, rel=0.05)
    assert est.model.k_g == pytest.approx(TRUE.k_g, rel=0.02)


def test_bad_frames_are_refused_and_counted_and_shapes_checked():
    est = SheepModelEstimator(2, 1)
    xs, xd = np.array([[1.0, 0.0], [1.5, 0.2]]), np.array([[0.0, 1.0]])
    assert est.update(0.0, xs, xd)
    assert not est.update(0.0, xs, xd)  # duplicate stamp
    assert not est.update(-1.0, xs, xd)  # out of order
    assert not est.update(0.1, [[np.nan, 0.0], [1.5, 0.2]], xd)
    assert not est.update(float('inf'), xs, xd)
    assert est.rejected == 4
    with pytest.raises(ValueError, match='sheep_xy'):
        est.update(0.2, xs[:1], xd)
    for kwargs in ({'frames': 4}, {'forgetting': 0.0}, {'prior_std': -1.0}):
        with pytest.raises(ValueError):
            SheepModelEstimator(2, 1, **kwargs)
    fresh = SheepModelEstimator(2, 1)
    assert fresh.model == fresh.prior  # no data: the prior


def _capped_flock(seed: int, cap: float, seconds: float = 3.0, rate: float = 100.0):
    """Poses of 4 sheep robots following TRUE at most at ``cap`` m/s, 2 dogs circling."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(1.0, 1.8, (4, 2))
    centre, phase, sub = xs.mean(axis=0), np.arange(2) * np.pi, 8

    def dogs(t):
        return centre + 0.6 * np.c_[np.cos(0.8 * t + phase), np.sin(0.8 * t + phase)]

    out = []
    for k in range(int(seconds * rate)):
        t = k / rate
        out.append((t, xs.copy(), dogs(t)))
        for s in range(sub):
            xs = xs + cap_speed(TRUE.velocity(xs, dogs(t + s / (sub * rate))), cap) / (sub * rate)
    return out


def test_sheep_robots_at_their_speed_cap_are_left_out_of_the_fit():
    """A capped sheep's velocity is the cap along the model's direction, not Phi theta: fitted
    anyway the gains come out far too small and 'determined'; with ``max_speed`` the frames at
    the cap are left out and the rest recover the truth."""
    frames = _capped_flock(1, cap=0.8)
    fits = {}
    for cap in (None, 0.8):
        est = SheepModelEstimator(
            4, 2, prior=SheepModel(), prior_std=10.0, noise_std=1e-4, frames=5, max_speed=cap
        )
        for t, xs, xd in frames:
            est.update(t, xs, xd)
        fits[cap] = est
    blind, aware = fits[None], fits[0.8]
    assert blind.saturated == 0 and all(blind.excitation.determined.values())
    assert blind.model.k_g < 0.7 * TRUE.k_g and blind.model.k_d < 0.7 * TRUE.k_d
    assert aware.saturated > 0 and aware.report()['saturated'] == aware.saturated
    for name in ('k_s', 'k_g', 'k_d', 'r_s'):
        assert getattr(aware.model, name) == pytest.approx(getattr(TRUE, name), rel=0.01), name


def test_a_flock_always_at_its_cap_leaves_the_estimate_at_the_prior_and_says_so():
    est = SheepModelEstimator(4, 2, prior=SheepModel(), max_speed=0.3)
    for t, xs, xd in _capped_flock(1, cap=0.3):
        est.update(t, xs, xd)
    assert est.saturated >= 4 * est.samples * 0.9
    assert not all(est.excitation.determined.values())
    assert est.model.k_g == pytest.approx(SheepModel().k_g, rel=0.3)


@pytest.mark.parametrize('bad', [0.0, -1.0, float('nan'), float('inf')])
def test_a_bad_speed_cap_is_refused_by_name(bad):
    with pytest.raises(ValueError, match='max_speed must be > 0'):
        SheepModelEstimator(2, 1, max_speed=bad)
