"""The planning oracle: its tick map, a planned defence replayed in the simulator, the CLI."""

import csv

import numpy as np
import pytest

from herding_ros.sim.simulation import SheepIntegrator, simulate
from herding_ros.study.config import load_config
from herding_ros.study.families import random_scenario, run_seed
from herding_ros.study.montecarlo import main as montecarlo_main
from herding_ros.study.oracle import best_defence, main, oracle_table, plan_defence, tick_map

#: Transit, 2 sheep v 2 dogs, study seed 0, run 7: the practical controller lets a sheep
#: into the zone although a dog can get to the flock's way in first (head start +0.36 s).
RUN_LOST_BY_PRACTICAL = 7


@pytest.fixture(scope='module')
def transit_2v2():
    cfg = load_config()
    cfg['dog_max_speed'] = 2.0  # experiments/speed_limited.yaml
    return random_scenario(
        'transit', 2, 2, run_seed(0, 2, 2, RUN_LOST_BY_PRACTICAL), cfg, controller='practical'
    )


def test_one_rk4_step_per_tick_matches_the_studys_ten(transit_2v2):
    """The oracle integrates coarser than the study; along a run the two stay within 1 mm."""
    sc = transit_2v2
    step = tick_map(sc)
    fine = SheepIntegrator(sc.model, 2, 2)
    xs, xd = np.array(sc.sheep, float), np.array(sc.dogs, float)
    u = np.array([[2.0, 0.0], [0.0, -2.0]])
    worst = 0.0
    for _ in range(50):
        coarse = np.array(step(xs.ravel(), xd.ravel(), u.ravel())).reshape(-1, 2)
        xs, xd = fine.advance(xs, xd, u, 1.0 / sc.control_rate, sc.substeps)
        worst = max(worst, float(np.abs(coarse - xs).max()))
    assert 0.0 < worst < 1e-3
    ten = np.array(tick_map(sc, substeps=10)(xs.ravel(), xd.ravel(), u.ravel())).ravel()
    again, _ = fine.advance(xs, xd, u, 1.0 / sc.control_rate, 10)
    np.testing.assert_allclose(ten, again.ravel(), atol=1e-12)


def test_plan_defends_a_run_the_practical_controller_loses(transit_2v2):
    sc = transit_2v2
    lost = simulate(sc, sc.policy())
    assert not lost.metrics['success']
    plan = plan_defence(sc, horizon=1.0)
    m = plan.replay.metrics
    assert plan.defended and m['success'] and not m['collided']
    assert plan.planned_margin > 0
    assert m['max_dog_speed'] <= sc.dog_max_speed + 1e-9
    assert m['closest_dog_sheep'] >= sc.r_s
    # The replay applied the plan for its 50 ticks, then the practical controller took over.
    assert plan.u.shape == (50, 2, 2)
    np.testing.assert_allclose(plan.replay.dog_velocity[:50], plan.u, atol=1e-9)
    assert plan.replay.status[:50] == ['planned'] * 50 and plan.replay.status[50] != 'planned'


def test_best_defence_stops_at_the_first_start_that_defends(transit_2v2):
    plan, attempts = best_defence(transit_2v2)
    assert plan.defended
    assert attempts[-1]['defended'] and not any(a['defended'] for a in attempts[:-1])
    assert attempts[0]['warm_start'] == 'practical'


@pytest.mark.parametrize(
    'change, match',
    [
        ({'controller': 'paper', 'dog_max_speed': None}, 'speed-capped'),
        ({'zones': [], 'pens': []}, 'zone or a pen'),
    ],
)
def test_bad_scenarios_are_refused(transit_2v2, change, match):
    with pytest.raises(ValueError, match=match):
        plan_defence(transit_2v2.with_(**change))


@pytest.mark.parametrize('horizon', [0.0, -1.0, float('nan'), float('inf')])
def test_bad_horizons_are_refused(transit_2v2, horizon):
    with pytest.raises(ValueError, match='horizon'):
        plan_defence(transit_2v2, horizon=horizon)


def test_table_counts_practical_and_plan_wins():
    rows = [
        dict(n_sheep=2, n_dogs=2, practical_success=True, defended=True, head_start=0.1),
        dict(n_sheep=2, n_dogs=2, practical_success=False, defended=True, head_start=-0.2),
        dict(n_sheep=2, n_dogs=2, practical_success=False, defended=False, head_start=-0.3),
    ]
    text = oracle_table(rows)
    assert '| **2** | 1 / 2 of 3 |' in text
    assert 'first: 1 runs, practical won 1, practical or a plan 1.' in text
    assert 'no dog can: 2 runs, practical won 0, practical or a plan 1.' in text


@pytest.mark.slow
def test_cli_plans_only_the_lost_runs_of_a_study(tmp_path, capsys):
    config = tmp_path / 'limited.yaml'
    config.write_text('dog_max_speed: 2.0\n')
    study = tmp_path / 'study'
    assert (
        montecarlo_main(
            [
                '--sheep',
                '2',
                '--dogs',
                '2',
                '--runs',
                '8',
                '--collision',
                'on',
                '--controller',
                'practical',
                '--scenario',
                'transit',
                '--seed',
                '0',
                '--config',
                str(config),
                '--no-progress',
                '--out',
                str(study),
            ]
        )
        == 0
    )
    assert main(['--study', str(study), '--workers', '2', '--draw', str(tmp_path / 'draw')]) == 0
    with open(study / 'oracle.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    for r in rows:
        assert (r['planned'] == 'True') == (r['practical_success'] == 'False')
        if r['defended'] == 'True' and r['planned'] == 'True':
            assert float(r['closest_zone_margin']) >= 0 and float(r['closest_dog_sheep']) >= 0.15
    assert rows[RUN_LOST_BY_PRACTICAL]['defended'] == 'True'
    drawn = {p.name for p in (tmp_path / 'draw').glob('oracle_*.png')}
    assert f'oracle_transit_2v2_{rows[RUN_LOST_BY_PRACTICAL]["seed"]}.png' in drawn
    assert len(drawn) == sum(r['planned'] == 'True' and r['defended'] == 'True' for r in rows)
    assert 'of 8' in (study / 'oracle.md').read_text()


@pytest.mark.parametrize(
    'argv, flag',
    [
        (['--study', 'no/such/folder'], '--study'),
        (['--horizon', '0'], '--horizon'),
        (['--horizon', 'nan'], '--horizon'),
        (['--workers', '0'], '--workers'),
        (['--max-iter', '0'], '--max-iter'),
        (['--runs', '0'], '--runs'),
    ],
)
def test_cli_bad_arguments_exit_2(argv, flag, tmp_path, capsys):
    if argv[0] != '--study':
        argv = ['--study', str(tmp_path)] + argv
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert f'error: {flag}' in capsys.readouterr().err


def test_the_oracle_table_puts_the_studys_other_controllers_beside_the_plans():
    from herding_ros.study.oracle import oracle_table

    rows = [
        {
            'n_sheep': 2,
            'n_dogs': 2,
            'run': r,
            'head_start': 0.1 if r else -0.2,
            'practical_success': r == 0,
            'defended': r < 2,
        }
        for r in range(3)
    ]
    text = oracle_table(rows, {'predictive': {(2, 2, 0): True, (2, 2, 2): True}})
    assert 'practical / predictive / practical or an oracle plan' in text
    assert '1 / 2 / 2 of 3' in text
    assert 'practical won 0, predictive 1, practical or a plan 1.' in text
    assert 'practical / practical or an oracle plan' in oracle_table(rows)


# --- Robot-aware plans: the arena family's capped robots on the table -----------------


@pytest.fixture(scope='module')
def arena_1v1():
    cfg = load_config(family='arena')
    return random_scenario('arena', 1, 1, run_seed(0, 1, 1, 0), cfg, controller='practical')


def test_plans_change_velocity_every_tick_for_the_papers_agents_and_every_01_s_on_the_table(
    transit_2v2, arena_1v1
):
    from herding_ros.study.oracle import ROBOT_PLAN_STEP, plan_block

    assert plan_block(transit_2v2) == 1
    assert plan_block(arena_1v1) == round(ROBOT_PLAN_STEP * arena_1v1.control_rate) > 1
    assert plan_block(transit_2v2, 0.1) == round(0.1 * transit_2v2.control_rate)
    for bad in (0.0, -0.1, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='plan step'):
            plan_block(arena_1v1, bad)


def test_the_robot_tick_map_keeps_capped_sheep_under_their_cap(arena_1v1):
    """A plan must not count on pushing a sheep robot faster than it drives."""
    sc = arena_1v1
    step = tick_map(sc, block=5)
    dt = 5.0 / sc.control_rate
    sheep, dogs = np.array(sc.sheep, float), np.array(sc.dogs, float)
    # A dog right behind the sheep: the unbounded model would push it at many times the cap.
    dogs = sheep + np.array([[0.16, 0.0]])
    after = np.array(step(sheep.ravel(), dogs.ravel(), np.zeros(2))).reshape(-1, 2)
    moved = np.linalg.norm(after - sheep, axis=1)
    assert 0.5 * sc.sheep_max_speed * dt < moved.max() <= sc.sheep_max_speed * dt + 1e-9


def test_a_robot_plan_keeps_inside_the_walls_under_its_share_of_the_cap(arena_1v1):
    from herding_ros.study.oracle import ROBOT_PLAN_SPEED, plan_block

    sc = arena_1v1
    plan = plan_defence(sc, horizon=2.0, max_iter=60)
    block = plan_block(sc)
    K = round(2.0 * sc.control_rate / block)
    assert plan.u.shape == (K * block, 1, 2)
    blocks = plan.u.reshape(K, block, 1, 2)
    np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], block, axis=1))
    assert np.linalg.norm(plan.u, axis=2).max() <= ROBOT_PLAN_SPEED * sc.dog_max_speed + 1e-6
    path = np.asarray(sc.dogs)[None] + np.cumsum(plan.u, axis=0) / sc.control_rate
    xmin, xmax, ymin, ymax = sc.arena
    w = sc.wall_margin
    assert (path[..., 0] >= xmin + w - 1e-6).all() and (path[..., 0] <= xmax - w + 1e-6).all()
    assert (path[..., 1] >= ymin + w - 1e-6).all() and (path[..., 1] <= ymax - w + 1e-6).all()
    # The replay is a robot run: capped, on the table, planned first, then practical.
    m = plan.replay.metrics
    assert m['max_dog_speed'] <= sc.dog_max_speed + 1e-9
    assert plan.replay.status[: K * block] == ['planned'] * (K * block)
    assert plan.replay.status[K * block] != 'planned'


def test_cli_rejects_a_bad_plan_step(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--study', str(tmp_path), '--plan-step', '0'])
    assert exc.value.code == 2
    assert 'error: --plan-step' in capsys.readouterr().err


def test_cli_head_start_only_plans_just_the_runs_a_dog_can_reach_first(tmp_path):
    """On the table a plan takes minutes: the flag keeps the runs the targets are about."""
    from herding_ros.study.results import COLUMNS

    heads = [0.4, -0.3, 0.0, None, -1.0]
    with open(tmp_path / 'results.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for run, hs in enumerate(heads):  # all won: nothing to plan, only to select
            w.writerow(
                dict(
                    scenario='arena',
                    controller='practical',
                    model='known',
                    n_sheep=1,
                    n_dogs=1,
                    collision=True,
                    run=run,
                    seed=run,
                    success=True,
                    collided=False,
                    head_start='' if hs is None else hs,
                )
            )
    (tmp_path / 'summary.json').write_text('{"config": {}}')
    assert main(['--study', str(tmp_path), '--head-start-only']) == 0
    with open(tmp_path / 'oracle.csv') as fh:
        assert [int(r['run']) for r in csv.DictReader(fh)] == [0, 2]
    assert main(['--study', str(tmp_path)]) == 0
    with open(tmp_path / 'oracle.csv') as fh:
        assert len(list(csv.DictReader(fh))) == len(heads)
