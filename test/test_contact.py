"""Robot bodies that touch: no overlap, no robot through a wall, contacts counted, in the
core's contact model, the arena loop, mock_vicon and the node's defaults."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist

from herding_ros.core.unicycle import bumper
from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.herding_sim import main as herding_sim
from herding_ros.nodes.mock_vicon import MockVicon
from herding_ros.sim.contact import Bodies, class_counts
from herding_ros.sim.outcome import Trajectory, outcome_metrics
from herding_ros.sim.scenario import default_arena
from herding_ros.sim.simulation import simulate

R = 0.07


def _drive(bodies, centres, velocity, steps=200, h=0.01):
    """Move the centres at their velocities and resolve contacts after every step."""
    closest = np.inf
    for _ in range(steps):
        centres += h * velocity
        bodies.resolve(centres)
        d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
        closest = min(closest, d[np.triu_indices(len(centres), 1)].min(initial=np.inf))
    return closest


def test_two_robots_driven_head_on_stop_in_contact_without_overlap_and_are_counted():
    bodies = Bodies(2, R)
    centres = np.array([[-0.5, 0.0], [0.5, 0.0]])
    closest = _drive(bodies, centres, np.array([[0.3, 0.0], [-0.3, 0.0]]))
    assert closest >= 2 * R - 1e-9  # never inside each other
    assert np.linalg.norm(centres[0] - centres[1]) == pytest.approx(2 * R, abs=1e-9)
    np.testing.assert_allclose(centres.mean(axis=0), 0.0, atol=1e-12)  # both stalled
    assert class_counts(bodies, [0], [1])['contacts_dog_sheep'] == 1  # one contact, held


def test_a_robot_driven_into_a_wall_slides_along_it():
    bodies = Bodies(1, R, (-1.0, 1.0, -1.0, 1.0))
    centres = np.array([[0.8, -0.5]])
    _drive(bodies, centres, np.array([[0.3, 0.3]]), steps=100)  # 1 s, diagonally
    assert centres[0, 0] == pytest.approx(1.0 - R)  # pressed against x = 1
    assert centres[0, 1] == pytest.approx(-0.2)  # still moving along it
    assert bodies.wall_events[0] == 1


def test_a_dog_pushing_a_sheep_robot_moves_it():
    bodies = Bodies(2, R)
    centres = np.array([[0.0, 0.0], [0.2, 0.0]])
    closest = _drive(bodies, centres, np.array([[0.2, 0.0], [0.0, 0.0]]), steps=100)
    assert closest >= 2 * R - 1e-9
    assert centres[1, 0] > 0.2 + 0.05  # pushed ahead of the dog
    assert centres[1, 0] - centres[0, 0] == pytest.approx(2 * R, abs=1e-9)


def test_a_pile_of_robots_in_a_corner_ends_without_overlap():
    rng = np.random.default_rng(4)
    bodies = Bodies(8, R, (0.0, 1.0, 0.0, 1.0))
    centres = rng.uniform(0.3, 0.7, (8, 2))
    centres[:] = centres[np.argsort(centres[:, 0])]
    velocity = np.tile([[-0.4, -0.4]], (8, 1))  # all into the corner
    _drive(bodies, centres, velocity, steps=300)
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)[np.triu_indices(8, 1)]
    assert d.min() >= 2 * R - 1e-6 and (centres >= R - 1e-9).all()


def test_the_metrics_on_a_hand_built_trajectory():
    sc = default_arena()
    t = np.arange(3) * 0.1
    sheep = np.array([[[0.0, 0.9], [0.2, 0.9], [1.0, 0.0]]] * 3)
    dogs = np.array(
        [[[-1.0, 0.0], [-0.7, 0.0]], [[-1.0, 0.0], [-0.8, 0.0]], [[-1.0, 0.0], [-0.86, 0.0]]]
    )
    traj = Trajectory(
        t,
        sheep,
        dogs,
        np.zeros((2, 2, 2)),
        contacts={'contacts_dog_dog': 1, 'contacts_sheep_wall': 2},
    )
    m = outcome_metrics(sc, traj, 0, 0.0)
    assert m['closest_dog_dog'] == pytest.approx(0.14)
    assert m['closest_sheep_sheep'] == pytest.approx(0.2)
    assert m['closest_wall'] == pytest.approx(sc.arena[3] - 0.9)  # a sheep near the top
    assert (m['contacts_dog_dog'], m['contacts_sheep_wall'], m['contacts_dog_sheep']) == (1, 2, 0)
    assert m['collided']  # a dog touched a dog
    traj.contacts = {'contacts_sheep_sheep': 3, 'contacts_sheep_wall': 2}
    assert not outcome_metrics(sc, traj, 0, 0.0)['collided']  # only sheep touched


def test_the_default_arena_keeps_every_body_apart():
    sc = default_arena()
    m = simulate(sc, sc.policy()).metrics
    assert m['success']
    assert (
        min(m['closest_dog_dog'], m['closest_sheep_sheep'], m['closest_dog_sheep'])
        >= 2 * sc.robot_radius - 1e-9
    )
    assert m['contacts_dog_dog'] == m['contacts_dog_sheep'] == m['contacts_dog_wall'] == 0
    assert not m['collided']


@pytest.mark.parametrize('kind', ['practical', 'predictive', 'parked'])
def test_robot_dogs_keep_apart_by_default(kind):
    """Two robot dogs started 0.3 m apart, both drawn to one flock: the 'auto' separation
    keeps their bodies apart (parked: its ring of places)."""
    sc = default_arena().with_(controller=kind, dogs=[[-0.6, 0.0], [-0.6, 0.3]], duration=10.0)
    assert sc.separation_radius == pytest.approx(
        2 * (sc.robot_radius + sc.offset_distance)
        + (sc.loop_latency + 1 / sc.control_rate) * 2 * sc.dog_max_speed
    )
    m = simulate(sc, sc.policy()).metrics
    assert m['contacts_dog_dog'] == 0 and m['closest_dog_dog'] > 2 * sc.robot_radius


def test_the_paper_controller_keeps_dogs_apart_only_on_request():
    sc = default_arena().with_(controller='paper')
    assert sc.separation_radius is None
    assert sc.with_(dog_separation=0.3).separation_radius == 0.3
    assert default_arena().with_(dog_mode='point').separation_radius is None


def test_sheep_robots_stop_short_of_a_body_ahead_and_still_turn():
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    u = np.array([[0.3, 0.1], [0.3, 0.1]])
    out = bumper(u, poses, poses[:, :2], reach=0.2)
    np.testing.assert_allclose(out, u)  # nothing within reach
    near = poses.copy()
    near[1, 0] = 0.15
    out = bumper(u, near, near[:, :2], reach=0.2)
    np.testing.assert_allclose(out[0], [0.0, 0.1])  # v = 0, the turn kept
    np.testing.assert_allclose(out[1], u[1])  # the one ahead drives away


@pytest.mark.parametrize('value', [0.0, -0.1, float('nan'), float('inf')])
def test_a_bad_robot_radius_is_refused_by_name(value):
    with pytest.raises(ValueError, match='robot_radius'):
        default_arena().with_(robot_radius=value)


@pytest.mark.parametrize(
    'dogs, named',
    [([[-0.6, 0.0], [-0.6, 0.05]], 'overlap'), ([[-1.43, 0.0], [-0.6, 0.5]], 'not inside')],
)
def test_bodies_that_overlap_or_leave_the_table_at_the_start_exit_2(dogs, named, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        herding_sim(['--realtime-factor', 'inf', '--set', f'dogs={dogs}', '--out', str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and named in err and len(err.splitlines()) == 1
    with pytest.raises(ValueError, match=named):
        sc = default_arena().with_(dogs=dogs)
        simulate(sc, sc.policy())


def test_the_nodes_default_keeps_two_dogs_apart_in_a_mock_arena(ros):
    """mock_vicon's robots and dog_controller on its defaults (robot dogs, the practical
    controller): two dogs that start 0.3 m apart with the flock ahead never touch."""
    names = ['dog1', 'dog2', 'sheep1']
    vicon = ros.add(
        MockVicon,
        robot_names=names,
        arena=[-1.5, 2.5, -1.0, 1.0],
        initial_poses=[-0.6, 0.0, 0.0, -0.6, 0.3, 0.0, 0.4, 0.1, math.pi],
        mocap_rate=100.0,
    )
    node = ros.add(
        DogController,
        sheep_names=['sheep1'],
        dog_names=['dog1', 'dog2'],
        sheep_mode='robot',
        zones=[0.9, 0.1, 0.25],
        goal=[0.9, 0.1],
        controller='practical',
        dog_max_speed=0.3,
        control_rate=20.0,
    )
    radius = node.controller.separation_barrier.radius
    assert radius == pytest.approx(2 * (0.07 + 0.06) + (1 / 20.0) * 2 * 0.3)
    cmds = ros.collect(Twist, '/dog1/cmd_vel')
    closest = np.inf
    for _ in range(60):  # 3 s of simulated time
        ros.advance(0.05)
        closest = min(closest, float(np.linalg.norm(vicon.poses[0, :2] - vicon.poses[1, :2])))
    assert any(c.linear.x != 0 for c in cmds)  # the dogs drove
    assert closest > 2 * 0.07
    assert class_counts(vicon.bodies, [0, 1], [2])['contacts_dog_dog'] == 0


def test_mock_vicon_refuses_robots_that_start_inside_each_other(ros):
    with pytest.raises(ValueError, match='overlap'):
        ros.add(MockVicon, robot_names=['a', 'b'], initial_poses=[0.0, 0.0, 0.0, 0.05, 0.0, 0.0])
