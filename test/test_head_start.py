"""The dogs' head start: the undisturbed flock's first breach, and the nearest dog's race to it."""

import math

import numpy as np
import pytest

from herding_ros.sim.head_start import flock_arrival, head_start
from herding_ros.sim.scenario import Scenario

RATE = 50.0


def _one_sheep(x0=1.5, goal=-2.0, radius=0.3, dogs=((0.0, 1.0),), speed=2.0, **kw):
    return Scenario(
        sheep=[[x0, 0.0]],
        dogs=[list(d) for d in dogs],
        goal=(goal, 0.0),
        zones=[(0.0, 0.0, radius)],
        dog_max_speed=speed,
        control_rate=RATE,
        duration=5.0,
        **kw,
    )


def test_arrival_matches_the_closed_form_of_one_sheep():
    """One sheep, goal beyond the zone: x(t) = g + (x0 - g) exp(-k_G t), breach at x = r."""
    sc = _one_sheep()
    t_star = math.log((1.5 + 2.0) / (0.3 + 2.0))  # k_G = 1
    arrival = flock_arrival(sc)
    tick = math.ceil(t_star * RATE) / RATE  # first sampled tick inside
    assert arrival.time == pytest.approx(tick, abs=1e-9)
    x_tick = -2.0 + 3.5 * math.exp(-tick)
    np.testing.assert_allclose(arrival.point, [x_tick, 0.0], atol=1e-6)


def test_dogs_do_not_disturb_the_reference_flock():
    """k_D = 0 for the reference: a dog right in the flock's way changes nothing."""
    free = flock_arrival(_one_sheep(dogs=[(3.0, 3.0)]))
    blocked = flock_arrival(_one_sheep(dogs=[(0.8, 0.0)]))
    assert free.time == blocked.time
    np.testing.assert_allclose(free.point, blocked.point)


def test_head_start_is_arrival_minus_the_nearest_dogs_travel_time():
    sc = _one_sheep(dogs=[(0.0, 1.0), (2.5, 2.5)], speed=2.0)
    arrival = flock_arrival(sc)
    nearest = min(np.linalg.norm(np.array(d) - arrival.point) for d in sc.dogs)
    assert head_start(sc) == pytest.approx(arrival.time - nearest / 2.0)
    slower = head_start(sc.with_(dog_max_speed=0.5))
    assert slower == pytest.approx(arrival.time - nearest / 0.5) and slower < head_start(sc)
    assert head_start(sc.with_(dog_max_speed=None)) == pytest.approx(arrival.time)


def test_a_flock_that_never_breaches_has_an_infinite_head_start():
    sc = _one_sheep(x0=1.5, goal=3.0)  # heads away from the zone
    assert flock_arrival(sc).time is None and head_start(sc) == math.inf


def test_a_pen_is_breached_on_the_way_out():
    sc = Scenario(
        sheep=[[0.2, 0.0]],
        dogs=[[0.0, 1.0]],
        goal=(3.0, 0.0),
        zones=[],
        pens=[(0.0, 0.0, 1.0)],
        dog_max_speed=2.0,
        control_rate=RATE,
        duration=5.0,
    )
    arrival = flock_arrival(sc)
    t_star = math.log((3.0 - 0.2) / (3.0 - 1.0))
    assert arrival.time == pytest.approx(math.ceil(t_star * RATE) / RATE, abs=1e-9)
    assert np.linalg.norm(arrival.point) > 1.0
    sc_in = sc.with_(goal=(0.5, 0.0))  # goal inside the pen: never leaves
    assert head_start(sc_in) == math.inf


def test_the_study_records_head_start_and_splits_success(tmp_path):
    from herding_ros.study.montecarlo import main
    from herding_ros.study.results import read_rows, summarise
    from herding_ros.study.tables import tables_markdown

    out = tmp_path / 'mc'
    assert (
        main(
            [
                '--sheep',
                '2',
                '--dogs',
                '2,4',
                '--runs',
                '3',
                '--collision',
                'on',
                '--seed',
                '3',
                '--no-progress',
                '--controller',
                'parked',
                '--scenario',
                'transit',
                '--out',
                str(out),
            ]
        )
        == 0
    )
    rows = read_rows(out / 'results.csv')
    assert all(r['head_start'] is not None and math.isfinite(r['head_start']) for r in rows)
    cells = summarise(rows)['cells']
    for c in cells:
        assert c['ahead'] + c['behind'] == c['runs']
        assert c['ahead_success'] <= c['ahead'] and c['behind_success'] <= c['behind']
        won = sum(1 for r in rows if r['n_dogs'] == c['n_dogs'] and r['success'])
        assert c['ahead_success'] + c['behind_success'] == won
    text = tables_markdown(summarise(rows), [2], [2, 4], 'transit', 'cmd')
    ahead = sum(c['ahead'] for c in cells)
    assert f'yes in {ahead} runs, no in {6 - ahead}' in text
    by_dogs = {c['n_dogs']: c for c in cells}
    row = next(
        line for line in text.splitlines() if line.startswith('| **2** |') and ':' in line
    )  # the per-cell table
    assert row == (
        '| **2** | '
        + ' | '.join(f'{by_dogs[m]["ahead"]}: {by_dogs[m]["ahead_success"]}' for m in (2, 4))
        + ' |'
    )
