"""The geofence: the last check after the QP keeps every dog on the table."""

import numpy as np

from herding_ros.core.limits import geofence
from herding_ros.core.unicycle import offset_points

TABLE = (-1.0, 1.0, -0.5, 0.5)


def test_an_offset_point_near_an_edge_loses_only_its_outward_component():
    poses = np.array([[0.85, 0.0, 0.0], [0.0, 0.0, 0.0]])
    pts = offset_points(poses, 0.06)
    u = np.array([[0.3, 0.2], [0.3, 0.2]])
    out, fenced = geofence(u, pts, poses, TABLE, margin=0.15, body=0.09)
    np.testing.assert_allclose(out[0], [0.0, 0.2])  # along the wall: kept
    np.testing.assert_allclose(out[1], u[1])  # far from every wall: untouched
    assert fenced.tolist() == [True, False]
    back, _ = geofence(-u, pts, poses, TABLE, margin=0.15, body=0.09)
    np.testing.assert_allclose(back, -u)  # inwards: untouched


def test_a_centre_reversing_into_a_wall_is_stopped_but_may_turn():
    poses = np.array([[-0.93, 0.0, 0.0]])  # facing in, back to the wall
    pts = offset_points(poses, 0.06)  # 0.13 m from the wall
    u = np.array([[-0.1, 0.05]])
    out, fenced = geofence(u, pts, poses, TABLE, margin=0.1, body=0.09)
    e = np.array([1.0, 0.0])
    assert abs(out[0] @ e) < 1e-12 and out[0, 1] == 0.05 and fenced[0]


def test_no_arena_no_change():
    u = np.array([[5.0, 5.0]])
    out, fenced = geofence(u, u, np.array([[0.0, 0.0, 0.0]]), None, 0.15, 0.09)
    np.testing.assert_allclose(out, u)
    assert not fenced.any()


def test_the_arena_loop_fences_its_robot_dogs_as_the_node_does():
    """A policy that drives a dog straight at a wall: in the core loop it stops short of
    touching (the same geofence as dog_controller), and a sheep robot is unaffected."""
    from herding_ros.core.result import ControlResult
    from herding_ros.sim.scenario import default_arena
    from herding_ros.sim.simulation import simulate

    base = default_arena()
    xmin = base.arena[0]
    sc = base.with_(sheep=[[2.0, 0.6]], dogs=[[xmin + 0.5, 0.0]], duration=6.0, controller='parked')

    def west(sheep_xy, dog_xy):
        return ControlResult(np.array([[-0.3, 0.0]]), status='test')

    traj = simulate(sc, west)
    assert traj.metrics['contacts_dog_wall'] == 0
    gap = traj.dogs[:, 0, 0].min() - xmin
    assert base.robot_radius <= gap < base.robot_radius + 0.1  # it went to the wall
