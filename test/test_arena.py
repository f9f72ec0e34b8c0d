"""The arena as it is: robot dogs and sheep, wheel limits, motion capture, walls."""

import numpy as np
import pytest

from herding_ros import Scenario, load_scenario, simulate
from herding_ros.core.result import ControlResult
from herding_ros.core.row_modifiers import BodyRows
from herding_ros.sim.arena import MotionCapture
from herding_ros.sim.scenario import config_dir

HARDWARE = dict(
    dog_mode='robot', sheep_mode='robot', mocap_noise=0.002, mocap_latency=0.05, mocap_drop=0.1
)


class Constant:
    """A policy that asks every dog for one velocity, and records what it was shown."""

    def __init__(self, u) -> None:
        self.u, self.seen = np.asarray(u, dtype=float), []

    def __call__(self, sheep_xy, dog_xy):
        self.seen.append((sheep_xy.copy(), dog_xy.copy()))
        return ControlResult(np.tile(self.u, (len(dog_xy), 1)))


def _scenario(**kw):
    base = dict(
        sheep=[[1.5, 0.5]],
        dogs=[[0.0, 0.0]],
        zones=[(0.5, 0.0, 0.2)],
        goal=(0.5, 0.0),
        duration=2.0,
        control_rate=50.0,
        substeps=5,
        dog_mode='robot',
        sheep_mode='robot',
        sheep_max_speed=0.3,
        k_d=0.0,
    )
    base.update(kw)
    return Scenario(**base)


@pytest.mark.parametrize('name', ['arena', 'fig4_1v1', 'fig5_1v2'])
@pytest.mark.parametrize('cap, rate', [(0.2, 20.0), (1.0, 50.0)])
def test_hardware_figures_are_held_under_noise_latency_and_drops(name, cap, rate):
    sc = load_scenario(config_dir() / f'{name}.yaml').with_(
        **HARDWARE, dog_max_speed=cap, sheep_max_speed=cap, control_rate=rate
    )
    m = simulate(sc, sc.policy()).metrics
    assert m['success'] and not m['collided'], m
    assert m['closest_zone_margin'] > 0.03 and not m['off_table']
    assert m['max_dog_speed'] <= sc.wheel_max_speed + 1e-9


def test_the_default_arena_is_the_hardware_setup():
    from herding_ros import default_arena

    sc = default_arena()
    assert sc.dog_mode == sc.sheep_mode == 'robot' and sc.arena is not None
    assert sc.mocap_noise > 0 and sc.mocap_latency > 0 and sc.sheep_max_speed is not None
    assert sc.dog_max_speed <= sc.wheel_max_speed
    m = simulate(sc, sc.policy()).metrics
    assert m['success'] and m['closest_zone_margin'] > 0.05 and not m['collided']


def test_wheels_saturate_and_the_controller_sees_sheep_robots_at_their_offset_points():
    sc = _scenario(wheel_max_speed=0.25, sheep_max_speed=0.2)
    policy = Constant([5.0, 0.0])  # far above the wheels
    traj = simulate(sc, policy)
    speeds = np.linalg.norm(np.diff(traj.dogs, axis=0), axis=-1) * sc.control_rate
    assert speeds.max() <= 0.25 + 1e-9 and speeds.max() > 0.2
    sheep_v = np.linalg.norm(np.diff(traj.sheep, axis=0), axis=-1) * sc.control_rate
    assert sheep_v.max() <= 0.2 + 1e-6
    # No noise, no latency: the controller's sheep point is the robot's offset point.

    first_sheep, first_dogs = policy.seen[0]
    np.testing.assert_allclose(first_sheep, sc.sheep, atol=1e-12)
    np.testing.assert_allclose(first_dogs, sc.dogs, atol=1e-12)
    assert traj.metrics['max_sheep_speed'] <= 0.2 + 1e-6


def test_acceleration_limit_slows_the_start():
    fast = simulate(_scenario(), Constant([0.3, 0.0]))
    slow = simulate(_scenario(max_acceleration=0.5), Constant([0.3, 0.0]))
    d_fast = np.linalg.norm(fast.dogs[10] - fast.dogs[0])
    d_slow = np.linalg.norm(slow.dogs[10] - slow.dogs[0])
    assert d_slow < 0.7 * d_fast  # 0.2 s at 0.5 m/s^2


def test_walls_stop_robots_and_wall_rows_keep_dogs_inside():
    # A constant policy drives a robot dog at the wall: the geofence stops it short (the
    # physics that stops a body at a wall is test_contact's), and it never leaves the table.
    sc = _scenario(dogs=[[2.2, 0.0]], duration=3.0)
    traj = simulate(sc, Constant([0.5, 0.0]))
    xmax = sc.arena[1]
    assert traj.dogs[:, :, 0].max() <= xmax - sc.robot_radius + 1e-9
    assert traj.dogs[:, :, 0].max() > xmax - sc.robot_radius - 0.1  # it went to the wall
    assert traj.metrics['contacts_dog_wall'] == 0 and not traj.metrics['off_table']
    # The practical controller keeps its dogs off the walls (wall rows on by default).
    sc = load_scenario(config_dir() / 'fig5_1v2.yaml')
    m = simulate(sc, sc.policy()).metrics
    assert m['contacts_dog_wall'] == 0


def test_motion_capture_latency_drops_and_noise():
    sc = _scenario(mocap_latency=0.05, mocap_rate=100.0)
    rng = np.random.default_rng(0)
    truth = np.zeros((2, 3))
    cap = MotionCapture(sc, rng, truth)
    for k in range(11):  # 0 .. 0.1 s
        truth[:, 0] = k * 0.01
        cap.capture(k * 0.01, truth)
    seen = cap.read(0.1)
    assert seen[:, 0] == pytest.approx(0.05)  # the frame of t = 0.05
    dropped = MotionCapture(_scenario(mocap_drop=1.0), rng, np.zeros((1, 3)))
    dropped.capture(0.0, np.ones((1, 3)))
    assert dropped.read(1.0)[0, 0] == 0.0  # every frame missed
    noisy = MotionCapture(_scenario(mocap_noise=0.01), rng, np.zeros((1, 3)))
    for k in range(2000):
        noisy.capture(k * 0.01, np.zeros((1, 3)))
    xs = [f[1][0, 0] for f in noisy.frames]
    assert np.std(xs) == pytest.approx(0.01, rel=0.1)


def test_command_latency_delays_the_start():
    on_time = simulate(_scenario(), Constant([0.3, 0.0]))
    late = simulate(_scenario(cmd_latency=0.1), Constant([0.3, 0.0]))
    assert np.allclose(late.dogs[4], late.dogs[0])  # 80 ms: not yet moving
    assert not np.allclose(on_time.dogs[4], on_time.dogs[0])


def test_same_seed_same_run_other_seed_other_noise():
    sc = load_scenario(config_dir() / 'fig4_1v1.yaml').with_(duration=3.0)
    a, b = simulate(sc, sc.policy()), simulate(sc, sc.policy())
    c = simulate(sc.with_(seed=1), sc.with_(seed=1).policy())
    np.testing.assert_array_equal(a.sheep, b.sheep)
    assert not np.array_equal(a.sheep, c.sheep)


@pytest.mark.parametrize(
    'change, named',
    [
        ({'dog_mode': 'wheels'}, 'dog_mode'),
        ({'sheep_mode': 'ghost'}, 'sheep_mode'),
        ({'sheep_max_speed': -1.0}, 'sheep_max_speed'),
        ({'wheel_base': 0.0}, 'wheel_base'),
        ({'wheel_max_speed': float('nan')}, 'wheel_max_speed'),
        ({'max_acceleration': -2.0}, 'max_acceleration'),
        ({'mocap_drop': 1.5}, 'mocap_drop'),
        ({'mocap_noise': -0.1}, 'mocap_noise'),
        ({'mocap_latency': 'soon'}, 'mocap_latency'),
        ({'cmd_drop': 2.0}, 'cmd_drop'),
        ({'mocap_rate': 0.0}, 'mocap_rate'),
        ({'arena': [1.0, 0.0, 0.0, 1.0]}, 'arena'),
        ({'arena': [0, 1]}, 'arena'),
        ({'walls': 'maybe'}, 'walls'),
        ({'seed': -1}, 'seed'),
        ({'seed': 1.5}, 'seed'),
        ({'robot_radius': 2.0}, 'robot_radius'),
    ],
)
def test_bad_arena_values_are_refused_by_name(change, named):
    with pytest.raises(ValueError, match=named):
        _scenario(**change)


def test_arena_family_study_runs_on_the_table(tmp_path):
    from herding_ros.study.montecarlo import main
    from herding_ros.study.results import read_rows

    assert (
        main(
            [
                '--scenario',
                'arena',
                '--sheep',
                '1,2',
                '--dogs',
                '1',
                '--runs',
                '2',
                '--collision',
                'on',
                '--controller',
                'practical,parked',
                '--no-progress',
                '--set',
                'duration=6',
                '--out',
                str(tmp_path),
            ]
        )
        == 0
    )
    rows = read_rows(tmp_path / 'results.csv')
    assert len(rows) == 8 and all(r['error'] is None for r in rows)
    assert all(r['max_dog_speed'] <= 0.3 + 1e-6 for r in rows)
    text = (tmp_path / 'tables.md').read_text()
    assert 'arena' in text and 'head start' in text


def test_robot_collisions_are_judged_on_bodies_not_on_the_controllers_radius():
    """Robots collide when their centres come within R_S, whatever radius the controller uses."""
    sc = _scenario(
        sheep=[[0.5, 0.6]],
        dogs=[[0.2, 0.6]],
        zones=[(2.0, -0.5, 0.2)],
        collision_radius=0.4,
        k_d=0.0,
        k_g=0.0,
        duration=1.0,
    )
    traj = simulate(sc, Constant([0.0, 0.0]))
    d = traj.metrics['closest_dog_sheep']
    assert 0.15 < d < 0.4 and not traj.metrics['collided']
    traj = simulate(sc, Constant([0.4, 0.0]))  # drives into the sheep
    assert traj.metrics['closest_dog_sheep'] < 0.15 and traj.metrics['collided']


# -- collision rows between robot bodies ---------------------------------------------


def _pair_controller(form='squared'):
    from herding_ros.core.barriers import ProtectedZone
    from herding_ros.core.controller import HerdingController
    from herding_ros.core.model import SheepModel

    ctrl = HerdingController.of(
        SheepModel(),
        2,
        2,
        zones=[ProtectedZone((0.0, 0.0), 0.3)],
        collision=True,
        collision_form=form,
        dog_max_speed=0.3,
        relax_penalty=1e4,
    )
    ctrl.use([BodyRows()])
    return ctrl


@pytest.mark.parametrize('form', ['squared', 'distance'])
def test_body_rows_are_the_compiled_rows_when_nothing_is_shifted_or_fleeing(form):
    ctrl = _pair_controller(form)
    xs = np.array([[1.0, 0.2], [1.2, -0.3]])
    xd = np.array([[0.7, 0.1], [0.9, -0.5]])
    A0, b0 = ctrl.all_constraints(xs, xd)
    ctrl.find(BodyRows).place(np.zeros((2, 2)), np.zeros((2, 2)))
    A1, b1 = ctrl.all_constraints(xs, xd)
    sl = ctrl.rows.slices['collision']
    np.testing.assert_allclose(A1, A0, atol=1e-12)  # same gradients everywhere
    other = np.ones(len(b0), dtype=bool)
    other[sl] = False
    np.testing.assert_allclose(b1[other], b0[other], atol=1e-12)
    # The paper's row credits a fleeing sheep's motion; the body row only a closing one.
    f = ctrl.model.velocity(xs, xd)
    z = (xs[:, None] - xd[None]).reshape(-1, 2)
    fleeing = np.einsum('ij,ij->i', z, np.repeat(f, 2, axis=0)) > 0
    assert fleeing.any() and (~fleeing).any()  # both kinds of pair
    np.testing.assert_allclose(b1[sl][~fleeing], b0[sl][~fleeing], atol=1e-12)
    assert (b1[sl][fleeing] < b0[sl][fleeing] - 1e-9).all()


def test_body_rows_see_bodies_that_touch_while_their_offset_points_are_apart():
    from herding_ros.core.unicycle import body_offsets, offset_points

    ctrl = _pair_controller()
    d = 0.06
    # A sheep facing the wall (+x) and a dog backing off it (-x): points 0.20 apart,
    # centres 0.08 apart (the sheep robots of the arena runs that collided).
    sheep = np.array([[2.30, 0.30, 0.0], [1.0, -0.6, 0.0]])
    dogs = np.array([[2.22, 0.30, np.pi], [0.2, -0.6, 0.0]])
    xs, xd = offset_points(sheep, d), offset_points(dogs, d)
    assert np.linalg.norm(xs[0] - xd[0]) == pytest.approx(0.20)
    paper = ctrl.solve(xs, xd)
    assert paper.min_collision_barrier > 0  # the points are clear
    ctrl.find(BodyRows).place(body_offsets(sheep, d), body_offsets(dogs, d))
    out = ctrl.solve(xs, xd)
    assert out.min_collision_barrier == pytest.approx(0.08**2 - 0.15**2)
    assert out.u[0] @ (xd[0] - xs[0]) > 0  # the dog moves off the sheep
    ctrl.find(BodyRows).place(None, None)
    assert ctrl.solve(xs, xd).min_collision_barrier == pytest.approx(paper.min_collision_barrier)


def test_body_rows_check_shapes_and_are_only_where_a_run_asks():
    ctrl = _pair_controller()
    xs, xd = np.array([[1.0, 0.2], [1.2, -0.3]]), np.array([[0.7, 0.1], [0.9, -0.5]])
    ctrl.find(BodyRows).place(np.zeros((2, 2)), np.zeros((3, 2)))  # three dogs' offsets
    with pytest.raises(
        ValueError, match='body offsets are for 2 sheep and 3 dogs, the rows for 2 and 2'
    ):
        ctrl.solve(xs, xd)
    with pytest.raises(ValueError, match='sheep_offsets'):
        ctrl.find(BodyRows).place(np.full((2, 2), np.nan), np.zeros((2, 2)))
    ctrl.find(BodyRows).place(None, None)
    paper = ctrl.all_constraints(xs, xd)[1]
    ctrl.use([])  # a run of point agents: no body rows
    assert ctrl.find(BodyRows) is None
    np.testing.assert_array_equal(ctrl.all_constraints(xs, xd)[1], paper)


def test_collision_bodies_option_by_kind_and_bad_values_by_name():
    from herding_ros import ControlSpec

    assert ControlSpec(controller='practical', dog_max_speed=0.3).uses_bodies
    assert not ControlSpec(controller='paper').uses_bodies
    assert ControlSpec(controller='paper', collision_bodies='on').uses_bodies
    assert not ControlSpec(
        controller='practical', dog_max_speed=0.3, collision_bodies='off'
    ).uses_bodies
    with pytest.raises(ValueError, match='collision_bodies'):
        ControlSpec(collision_bodies='yes')


def test_body_rows_keep_robots_further_apart_in_an_arena_run():
    """A 1 v 1 table layout where the sheep robot ends pressed against a wall."""
    from herding_ros.study.config import load_config
    from herding_ros.study.tasks import Task, simulate_task

    closest = {}
    for bodies in ('off', 'on'):
        config = load_config(None, [f'collision_bodies={bodies}'], family='arena')
        task = Task('arena', 'practical', 1, 1, True, 9, 1360281058)
        scenario, traj, _ = simulate_task(task, config)
        assert traj.metrics['contacts_sheep_wall'] > 0 and not traj.metrics['off_table']
        closest[bodies] = traj.metrics['closest_dog_sheep']
    assert closest['off'] < scenario.r_s  # bodies touched
    assert closest['on'] > closest['off'] + 0.03


def test_capped_model_reaches_the_rows_of_a_study_run_and_bad_values_are_named():
    """``capped_model: true`` builds rows whose sheep saturate at the family's sheep cap;
    on a 3 v 1 table layout they steer the lone dog differently (docs/arena.md)."""
    from herding_ros import ControlSpec
    from herding_ros.study.config import load_config
    from herding_ros.study.tasks import Task, simulate_task

    assert not ControlSpec(controller='practical', dog_max_speed=0.3).models_sheep_cap
    assert not ControlSpec(
        controller='practical', dog_max_speed=0.3, capped_model=True
    ).models_sheep_cap  # nothing to cap at
    with pytest.raises(ValueError, match='capped_model'):
        ControlSpec(capped_model='yes')
    margins = {}
    for capped in ('false', 'true'):
        config = load_config(None, [f'capped_model={capped}'], family='arena')
        task = Task('arena', 'practical', 3, 1, True, 0, 1731350734)
        scenario, traj, policy = simulate_task(task, config)
        ctrl = policy.controller
        assert ctrl.capped_model == (capped == 'true') and ctrl.sheep_max_speed == 0.3
        if ctrl.capped_model:
            assert ctrl.buffers.p[-1] == 0.3
        margins[capped] = traj.metrics['closest_zone_margin']
    assert abs(margins['true'] - margins['false']) > 1e-3


def test_collision_margin_covers_the_loop_latency_and_one_tick():
    from herding_ros import ControlSpec

    spec = ControlSpec(
        controller='practical', dog_max_speed=0.3, sheep_max_speed=0.2, control_rate=20.0
    )
    assert spec.collision_clearance == pytest.approx(0.15 + 0.05 * 0.5)  # one tick, no latency
    sc = _scenario(
        controller='practical',
        dog_max_speed=0.3,
        control_rate=20.0,
        mocap_latency=0.03,
        cmd_latency=0.02,
    )
    assert sc.loop_latency == pytest.approx(0.05)
    assert sc.collision_clearance == pytest.approx(0.15 + (0.05 + 0.05) * 0.6)
    points = sc.with_(dog_mode='point', sheep_mode='virtual')
    assert points.collision_clearance == pytest.approx(0.15)  # the paper's point agents
    assert sc.with_(collision_bodies='off').collision_clearance == pytest.approx(0.15)
    assert sc.with_(controller='paper').collision_clearance == pytest.approx(0.15)
    assert sc.with_(
        collision_margin=0.01, collision_radius=0.2
    ).collision_clearance == pytest.approx(0.21)
    controller = sc.build_controller(compile=False)
    sc.policy(controller)
    assert controller.collision_barrier.radius == pytest.approx(sc.collision_clearance)
    assert controller.sheep_max_speed == sc.sheep_max_speed == 0.3  # bounds closing credit
    for bad in (-0.1, 'wide', float('nan'), 2.0):
        with pytest.raises(ValueError, match='collision_margin'):
            ControlSpec(collision_margin=bad)


def test_the_collision_margin_keeps_bodies_apart_where_latency_made_them_touch():
    """The 1 v 1 table run above: with body rows alone the dog, seeing poses 30 ms old and
    acting 20 ms later, still grazes the sheep robot pinned at the wall."""
    from herding_ros.study.config import load_config
    from herding_ros.study.tasks import Task, simulate_task

    closest = {}
    for margin in ('0', 'auto'):
        config = load_config(None, [f'collision_margin={margin}'], family='arena')
        task = Task('arena', 'practical', 1, 1, True, 9, 1360281058)
        scenario, traj, _ = simulate_task(task, config)
        closest[margin] = traj.metrics['closest_dog_sheep']
        assert traj.metrics['success']
    assert closest['0'] < scenario.r_s < closest['auto']


def test_the_arena_study_defaults_to_the_tables_cells_and_names_a_bad_margin(tmp_path, capsys):
    """Without --sheep/--dogs the arena family runs 1-5 sheep x 1-3 dogs (ten robots do not
    fit the table's spacing), so a bad key is what the user hears about."""
    from herding_ros.study.families import DEFAULT_CELLS
    from herding_ros.study.montecarlo import main

    assert DEFAULT_CELLS['arena'] == ((1, 2, 3, 4, 5), (1, 2, 3))
    with pytest.raises(SystemExit) as exc:
        main(['--scenario', 'arena', '--set', 'collision_margin=-1', '--out', str(tmp_path)])
    assert exc.value.code == 2 and 'collision_margin' in capsys.readouterr().err


def test_body_rows_credit_a_capped_sheep_robot_at_most_its_cap():
    """A robot dog facing +x between a sheep just behind it and a sheep ahead that the
    model sends at it at 3 m/s (its goal lies behind the dog).  Crediting the model's
    closing speed asks the dog to back off at over 2 m/s while the sheep behind asks it
    forward: no command holds.  A sheep robot capped at 0.3 m/s closes at most at that,
    and the dog escapes forward, between the two."""
    from herding_ros.core.barriers import ProtectedZone
    from herding_ros.core.controller import HerdingController
    from herding_ros.core.model import SheepModel

    ctrl = HerdingController.of(
        SheepModel(goal=(-3.0, 0.0)),
        2,
        1,
        zones=[ProtectedZone((-3.0, 2.0), 0.3)],
        collision=True,
        collision_form='distance',
        dog_max_speed=0.3,
        relax_penalty=1e4,
    )
    ctrl.use([BodyRows()])
    xs = np.array([[-0.13, 0.0], [0.30, 0.0]])  # behind (touching), ahead
    xd = np.array([[0.06, 0.0]])  # offset point; centre at 0
    ctrl.find(BodyRows).place(np.zeros((2, 2)), np.array([[-0.06, 0.0]]))
    assert np.linalg.norm(ctrl.model.velocity(xs, xd)[1]) > 2.0
    uncapped = ctrl.solve(xs, xd)
    assert uncapped.status != 'solved'
    ctrl.sheep_max_speed = 0.3
    capped = ctrl.solve(xs, xd)
    assert capped.status == 'solved' and capped.u[0, 0] > 0.05  # forward, off the sheep


@pytest.mark.parametrize('form', ['squared', 'distance'])
@pytest.mark.parametrize('lookahead', [0.0, 0.02, 0.06])
def test_a_robot_dogs_body_row_is_the_rate_of_its_barrier_under_unicycle_motion(form, lookahead):
    """Finite differences: drive the robot (centre along its heading, heading turned by the
    sideways part of the offset-point command) and compare the change of h with the row."""
    from herding_ros.core.barriers import DogSheepCollision

    rows = DogSheepCollision(0.15, form)
    d, dt = 0.06, 1e-6
    sheep = np.array([[0.25, 0.12]])
    centre, theta = np.array([0.0, 0.0]), 0.7
    for u in (np.array([0.2, -0.1]), np.array([-0.05, 0.3]), np.array([0.0, 0.0])):
        e = np.array([np.cos(theta), np.sin(theta)])
        g, b, h = rows.body_rows(
            sheep, centre[None], np.zeros((1, 2)), 5.0, e[None], lookahead, np.array([d])
        )
        v, omega = e @ u, (np.array([-e[1], e[0]]) @ u) / d
        centre2, theta2 = centre + dt * v * e, theta + dt * omega
        e2 = np.array([np.cos(theta2), np.sin(theta2)])
        _, _, h2 = rows.body_rows(
            sheep, centre2[None], np.zeros((1, 2)), 5.0, e2[None], lookahead, np.array([d])
        )
        # The row reads 0.5 g . u <= ..., with g = -dh/dq: dh/dt = -2 (0.5 g) . u.
        assert (h2[0] - h[0]) / dt == pytest.approx(-2.0 * g[0] @ u, abs=1e-6)
    # q keeps radius + lookahead: the centre then keeps the radius.
    _, _, h = rows.body_rows(
        sheep, centre[None], np.zeros((1, 2)), 5.0, np.array([[1.0, 0.0]]), lookahead, np.array([d])
    )
    q = centre + lookahead * np.array([1.0, 0.0])
    dist = np.linalg.norm(sheep[0] - q)
    r = 0.15 + lookahead
    assert h[0] == pytest.approx(dist - r if form == 'distance' else dist**2 - r**2)


def test_a_robot_dogs_body_row_sees_only_the_command_along_its_heading():
    from herding_ros.core.barriers import DogSheepCollision

    rows = DogSheepCollision(0.15)
    sheep, dog, f = np.array([[1.0, 0.0]]), np.array([[0.8, 0.0]]), np.zeros((1, 2))
    point, _, _ = rows.body_rows(sheep, dog, f, 5.0)
    facing, _, _ = rows.body_rows(sheep, dog, f, 5.0, np.array([[-1.0, 0.0]]))
    sideways, _, _ = rows.body_rows(sheep, dog, f, 5.0, np.array([[0.0, 1.0]]))
    diagonal, _, _ = rows.body_rows(sheep, dog, f, 5.0, np.array([[np.sqrt(0.5)] * 2]))
    np.testing.assert_allclose(facing, point)  # along the heading: all of it
    np.testing.assert_allclose(sideways, 0.0)  # sideways it turns, centre stays
    np.testing.assert_allclose(diagonal, [[0.1, 0.1]])  # half of 0.2 along (1, 1)/sqrt 2
