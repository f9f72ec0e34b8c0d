"""dog_controller node: topics, parameters and every item of the safety list."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from visualization_msgs.msg import MarkerArray

from herding_ros.core.result import ControlResult
from herding_ros.core.row_modifiers import BodyRows
from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.messages import MarkerBoard, pose_msg

PARAMS = dict(
    sheep_names=['s1', 's2'],
    dog_names=['d1'],
    zones=[0.0, 0.0, 0.3],
    goal=[0.0, 0.0],
    control_rate=50.0,
    max_linear_speed=0.4,
    max_angular_speed=3.0,
    p1=3.0,
    p2=3.0,
)


def feed(ros, sheep=((0.6, 0.05), (0.65, -0.1)), dog=(1.2, 0.5, math.pi)):
    def publish():
        ros.publish_pose('s1', *sheep[0])
        ros.publish_pose('s2', *sheep[1])
        ros.publish_pose('d1', *dog)

    return publish


def test_commands_flow_and_respect_limits(ros):
    node = ros.add(DogController, **PARAMS)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    marks = ros.collect(MarkerArray, '/herding/markers')
    assert ros.advance(3.0, until=lambda: len(cmds) > 30 and diags and marks, every=feed(ros))
    assert node.controller.n_rows == 2 + 2  # zone block + allcol (collision default on)
    v = np.array([c.linear.x for c in cmds])
    w = np.array([c.angular.z for c in cmds])
    assert np.isfinite(v).all() and np.isfinite(w).all()
    assert np.abs(v).max() <= 0.4 + 1e-9 and np.abs(w).max() <= 3.0 + 1e-9
    assert np.abs(v).max() > 0 or np.abs(w).max() > 0  # the sheep are heading in
    keys = {kv.key for d in diags for s in d.status for kv in s.values}
    assert {'qp_status', 'solve_time_us', 'min_barrier', 'max_slack'} <= keys
    spaces = {m.ns for ma in marks for m in ma.markers}
    assert {
        'zones',
        'sheep',
        'dogs',
        'dog_headings',
        'dog_names',
        'dog_points',
        'sheep_points',
        'sheep_names',
    } <= spaces
    labels = {m.text for ma in marks for m in ma.markers if m.ns.endswith('_names')}
    assert labels == {'s1', 's2', 'd1'}


def test_zones_are_drawn_before_any_pose(ros):
    ros.add(DogController, **PARAMS)
    marks = ros.collect(MarkerArray, '/herding/markers')
    assert ros.advance(1.0, until=lambda: marks)  # no pose published at all
    assert {m.ns for m in marks[0].markers} == {'zones', 'state'}
    assert [m.text for m in marks[0].markers if m.ns == 'state'][0].startswith('STALE POSES')


@pytest.mark.parametrize('parts', [1, 3, 10, 60])
def test_a_marker_frame_spread_over_ticks_draws_every_marker_once(parts):
    names = {'sheep': [f's{i}' for i in range(7)], 'dog': ['d1', 'd2']}
    board = MarkerBoard([(0.0, 0.0, 0.3)], [(1.0, 1.0, 0.5)], names)
    sheep = np.c_[np.arange(7.0), np.zeros(7), np.full(7, np.nan)]
    dogs = np.array([[0.5, 0.5, 0.0], [-0.5, 0.5, 1.0]])
    poses = {'sheep': (sheep, sheep[:, :2]), 'dog': (dogs, dogs[:, :2])}
    whole = board.frame(Time(), poses).markers
    keys = [(m.ns, m.id) for m in whole]
    spread = [
        (m.ns, m.id, m.pose.position.x)
        for j in range(parts)
        for m in board.frame(Time(), poses, (j, parts)).markers
    ]
    assert sorted(k[:2] for k in spread) == sorted(keys)  # each marker once
    assert {m.ns for m in board.frame(Time(), poses, (0, parts)).markers} >= {
        'zones',
        'pens',
        'sheep',
        'dogs',
        'dog_headings',
        'sheep_points',
        'dog_points',
    }
    label_x = {k[1]: k[2] for k in spread if k[0] == 'sheep_names'}
    assert sorted(label_x.values()) == list(np.arange(7.0))  # each label at its robot


def test_missing_and_stale_poses_give_zero_twist(ros):
    node = ros.add(DogController, **PARAMS, pose_timeout=0.2)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(0.5)  # no poses at all
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)
    ros.advance(1.0, every=feed(ros))  # fresh poses: moving
    assert any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)
    ros.advance(0.3)  # poses stop, still within timeout
    del cmds[:]
    ros.advance(0.6)  # now older than 0.2 s
    assert cmds and cmds[-1].linear.x == 0 and cmds[-1].angular.z == 0
    assert node.stale_ticks > 0


@pytest.mark.parametrize('bad', ['nan_position', 'nan_orientation_dog', 'inf_position'])
def test_non_finite_poses_are_dropped(ros, bad):
    node = ros.add(DogController, **PARAMS)
    cmds = ros.collect(Twist, '/d1/cmd_vel')

    def publish():
        ros.publish_pose('s1', 0.6, 0.05)
        ros.publish_pose('s2', 0.65, -0.1)
        msg = pose_msg('PoseStamped', 1.2, 0.5, 0.0, ros.node.get_clock().now().to_msg(), 'world')
        if bad == 'nan_position':
            msg.pose.position.x = float('nan')
        elif bad == 'inf_position':
            msg.pose.position.y = float('inf')
        else:
            msg.pose.orientation.w = float('nan')  # a dog needs its heading
        from geometry_msgs.msg import PoseStamped

        ros.publish(PoseStamped, '/vicon/d1/d1', msg)

    ros.advance(0.8, every=publish)
    assert node.dogs.dropped > 0
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)


def test_failed_qp_gives_zero_twist_and_error_diagnostic(ros):
    node = ros.add(DogController, **PARAMS)
    node.policy = lambda xs, xd: ControlResult(
        np.full((1, 2), np.nan), ok=False, status='infeasible'
    )
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    ros.advance(0.8, every=feed(ros))
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)
    levels = [s.level for d in diags for s in d.status]
    assert DiagnosticStatus.ERROR in levels and node.failures > 0


def test_coincident_dog_and_sheep_are_handled_safely(ros):
    node = ros.add(DogController, **PARAMS, offset_distance=0.06)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    # The dog's offset point (x + 0.06) lands exactly on sheep s1.
    ros.advance(0.6, every=feed(ros, sheep=((1.06, 0.5), (0.7, -0.1)), dog=(1.0, 0.5, 0.0)))
    assert node.failures > 0
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)


def test_integer_literals_for_double_parameters(ros):
    node = ros.add(
        DogController, **{**PARAMS, 'control_rate': 20, 'k_g': 1, 'p1': 4, 'zones': [0, 0, 1]}
    )
    assert node.spec.control_rate == 20.0 and isinstance(node.spec.control_rate, float)
    assert node.controller.p1 == 4.0
    assert node.zones == [(0.0, 0.0, 1.0)]


@pytest.mark.parametrize(
    'override,match',
    [
        ({'control_rate': -5.0}, 'control_rate'),
        ({'zones': [0.0, 0.0]}, 'zones'),
        ({'zones': [0.0, 0.0, -1.0]}, 'zones'),
        ({'controller': 'magic'}, 'controller'),
        ({'dog_names': []}, 'dog_names'),
        ({'pose_type': 'Odometry'}, 'pose_type'),
        ({'k_d': 'abc'}, 'k_d'),
        ({'goal': [1.0]}, 'goal'),
        ({'sheep_names': ['a', 'a']}, 'sheep_names'),
        ({'zones': [], 'pens': []}, 'zone'),
    ],
)
def test_invalid_parameters_are_rejected_with_their_name(ros, override, match):
    with pytest.raises(ValueError, match=match):
        ros.add(DogController, **{**PARAMS, **override})


def test_practical_settings_are_parameters(ros):
    """practical.<field> reaches the practical controller and policy; bad values name it."""
    node = ros.add(
        DogController,
        **PARAMS,
        controller='practical',
        dog_max_speed=0.4,
        **{
            'practical.core_zone': 'nearest',
            'practical.slack_penalty': 10,
            'practical.zone_margin': 0.1,
        },
    )
    assert node.spec.settings.core_zone == 'nearest'
    assert node.spec.settings.slack_penalty == 10.0
    assert node.controller.zones[0].radius == pytest.approx(0.3 + 0.1)
    with pytest.raises(ValueError, match='core_zone'):
        ros.add(
            DogController,
            **PARAMS,
            controller='practical',
            dog_max_speed=0.4,
            **{'practical.core_zone': 'closest'},
        )
    with pytest.raises(ValueError, match='practical.gain'):
        ros.add(
            DogController,
            **PARAMS,
            controller='practical',
            dog_max_speed=0.4,
            **{'practical.gain': 'fast'},
        )


def test_transform_stamped_input(ros):
    ros.add(DogController, **PARAMS, pose_type='TransformStamped')
    cmds = ros.collect(Twist, '/d1/cmd_vel')

    def publish():
        for name, (x, y, th) in {
            's1': (0.6, 0.05, 0),
            's2': (0.65, -0.1, 0),
            'd1': (1.2, 0.5, math.pi),
        }.items():
            ros.publish_pose(name, x, y, th, pose_type='TransformStamped')

    ros.advance(
        1.5, until=lambda: any(c.linear.x != 0 or c.angular.z != 0 for c in cmds), every=publish
    )
    assert any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)


def test_practical_controller_option(ros):
    node = ros.add(DogController, **PARAMS, controller='practical', dog_max_speed=0.4)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(1.0, every=feed(ros))
    assert node.controller.qp_settings.dog_max_speed == 0.4
    assert node.controller.qp_settings.slack_penalty
    assert cmds and max(abs(c.linear.x) for c in cmds) <= 0.4 + 1e-9
    assert any(c.linear.x != 0 for c in cmds)


@pytest.mark.parametrize('bodies', ['auto', 'off'])
def test_the_collision_rows_are_told_where_the_dog_bodies_are(ros, bodies):
    node = ros.add(
        DogController, **PARAMS, controller='practical', dog_max_speed=0.4, collision_bodies=bodies
    )
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    assert ros.advance(1.0, until=lambda: len(cmds) > 5, every=feed(ros))
    if bodies == 'off':
        assert node.controller.find(BodyRows) is None
        return
    sheep_offsets, dog_offsets = node.controller.find(BodyRows).offsets
    np.testing.assert_allclose(sheep_offsets, 0.0)  # virtual sheep: points
    np.testing.assert_allclose(dog_offsets, [[0.06, 0.0]], atol=1e-9)  # facing -x
    from rclpy.parameter import Parameter

    [ok] = node.set_parameters([Parameter('collision_bodies', value='off')])  # live
    assert ok.successful
    ros.advance(0.2, every=feed(ros))
    assert node.controller.find(BodyRows) is None
    [bad] = node.set_parameters([Parameter('collision_bodies', value='maybe')])
    assert not bad.successful and 'collision_bodies' in bad.reason


def test_a_capped_model_keeps_its_cap_in_the_rows_and_refuses_to_lose_it_live(ros):
    """capped_model shapes the compiled rows: read-only; the cap itself may change live,
    but not turn off (or on), which would need other rows."""
    node = ros.add(
        DogController,
        **PARAMS,
        controller='practical',
        dog_max_speed=0.4,
        sheep_max_speed=0.3,
        capped_model=True,
    )
    assert ros.advance(1.0, until=lambda: node.policy is not None, every=feed(ros))
    assert node.controller.capped_model and node.controller.buffers.p[-1] == 0.3
    from rclpy.parameter import Parameter

    [ok] = node.set_parameters([Parameter('sheep_max_speed', value=0.5)])
    assert ok.successful
    assert ros.advance(1.0, until=lambda: node.policy is not None, every=feed(ros))
    assert node.controller.buffers.p[-1] == 0.5
    [bad] = node.set_parameters([Parameter('sheep_max_speed', value=0.0)])
    assert not bad.successful and 'sheep_max_speed' in bad.reason
    [bad] = node.set_parameters([Parameter('capped_model', value=False)])
    assert not bad.successful and 'capped_model' in bad.reason


def test_the_collision_margin_is_a_live_parameter(ros):
    """'auto' keeps one tick at the dogs' cap (a node cannot know its loop's latency);
    an operator who knows it gives the margin, live."""
    node = ros.add(DogController, **PARAMS, controller='practical', dog_max_speed=0.4)
    assert ros.advance(1.0, until=lambda: node.policy is not None, every=feed(ros))
    radius = node.spec.r_s
    assert node.controller.collision_barrier.radius == pytest.approx(
        radius + 0.4 / node.spec.control_rate
    )
    from rclpy.parameter import Parameter

    [ok] = node.set_parameters([Parameter('collision_margin', value=0.05)])
    assert ok.successful
    assert ros.advance(1.0, until=lambda: node.policy is not None, every=feed(ros))
    assert node.controller.collision_barrier.radius == pytest.approx(radius + 0.05)
    [bad] = node.set_parameters([Parameter('collision_margin', value=-0.1)])
    assert not bad.successful and 'collision_margin' in bad.reason
    assert node.controller.find(BodyRows).lookahead == pytest.approx(0.02)  # the default
    [ok] = node.set_parameters([Parameter('collision_lookahead', value=0.04)])
    assert ok.successful
    assert ros.advance(1.0, until=lambda: node.policy is not None, every=feed(ros))
    assert node.controller.find(BodyRows).lookahead == pytest.approx(0.04)
    [bad] = node.set_parameters([Parameter('collision_lookahead', value=-0.01)])
    assert not bad.successful


def test_parked_runs_as_parked_under_ros(ros):
    """controller:=parked is the parked baseline (no QP), not the paper controller."""
    node = ros.add(DogController, **{**PARAMS, 'controller': 'parked'})
    assert node.controller is None
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(0.5, every=feed(ros, dog=(1.2, 0.5, math.pi)))  # facing the zone centre
    assert node.policy is not None and type(node.policy).__name__ == 'ParkedPolicy'
    assert cmds and max(c.linear.x for c in cmds) > 0.3  # drives at the robot's cap


def test_herding_sim_gives_the_node_the_scenario_under_the_same_names(ros):
    """Every ControlSpec field of a scenario reaches dog_controller unchanged."""
    import dataclasses

    from herding_ros.control.predictive import PredictiveSettings
    from herding_ros.control.registry import spec_fields
    from herding_ros.nodes.herding_sim import node_parameters
    from herding_ros.sim.scenario import default_arena

    scenario = default_arena().with_(
        gamma=3.5, p1=2.5, collision_radius=0.12, practical={'core_zone': 'nearest'}
    )
    params = node_parameters(scenario)['dog_controller']
    params.pop('use_sim_time')
    node = ros.add(DogController, **params)
    for f in spec_fields():
        mine, theirs = getattr(node.spec, f.name), getattr(scenario, f.name)
        if f.name == 'practical':
            assert node.spec.settings == scenario.settings
        elif f.name == 'predictive':
            assert PredictiveSettings.from_dict(mine) == PredictiveSettings.from_dict(theirs)
        elif f.name == 'collision_margin':  # 'auto' resolved with the simulated latency
            assert mine == pytest.approx(scenario.latency_margin) and mine > 0
            assert node.spec.collision_clearance == pytest.approx(scenario.collision_clearance)
        elif f.name == 'dog_separation':  # 'auto' resolved with the simulated latency
            assert mine == pytest.approx(scenario.separation_radius) and mine > 0
            assert node.controller.separation_barrier.radius == pytest.approx(mine)
        else:
            assert mine == theirs, f.name
    assert dataclasses.asdict(node.spec.settings)['core_zone'] == 'nearest'


def test_enable_service_stops_and_restarts_the_dogs(ros):
    node = ros.add(DogController, **PARAMS)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    ros.advance(0.4, every=feed(ros))
    assert any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)
    reply = ros.call_enable(node, False)
    assert reply.success and 'disabled' in reply.message
    del cmds[:]
    ros.advance(1.2, every=feed(ros))
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)
    states = [kv.value for d in diags for s in d.status for kv in s.values if kv.key == 'enabled']
    assert 'False' in states
    assert all(s.name == 'herding_ros: /dog_controller' for d in diags for s in d.status)
    assert ros.call_enable(node, True).success
    del cmds[:]
    ros.advance(0.4, every=feed(ros))
    assert any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)


def test_start_disabled_sends_only_zero_until_enabled(ros):
    node = ros.add(DogController, **PARAMS, start_enabled=False)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(0.6, every=feed(ros))
    assert cmds and all(c.linear.x == 0 and c.angular.z == 0 for c in cmds)
    assert ros.call_enable(node, True).success
    del cmds[:]
    ros.advance(0.4, every=feed(ros))
    assert any(c.linear.x != 0 or c.angular.z != 0 for c in cmds)


def test_live_parameter_changes_apply_or_are_refused_never_ignored(ros):
    from rclpy.parameter import Parameter

    node = ros.add(DogController, **PARAMS)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    [ok] = node.set_parameters([Parameter('max_linear_speed', value=0.05)])
    assert ok.successful
    [ok] = node.set_parameters([Parameter('max_pose_speed', value=2.5)])
    assert ok.successful and node.sheep.max_speed == node.dogs.max_speed == 2.5
    ros.advance(0.6, every=feed(ros))
    assert cmds and max(abs(c.linear.x) for c in cmds) <= 0.05 + 1e-9
    # Controller parameters: applied at the next tick on the same compiled controller.
    compiled = node.controller
    changes = [
        Parameter('zones', value=[0.1, 0.0, 0.25]),
        Parameter('p1', value=5.0),
        Parameter('gamma', value=3.0),
        Parameter('k_g', value=0.9),
        Parameter('control_rate', value=25.0),
    ]
    assert all(r.successful for r in node.set_parameters(changes))
    ros.advance(0.2, every=feed(ros))
    assert node.controller is compiled and node.controller.zones[0].radius == 0.25
    assert node.controller.p1 == 5.0 and node.controller.gamma == 3.0
    assert node.controller.model.k_g == 0.9
    assert node.timer.timer_period_ns == 40_000_000
    # Refused, with the reason, and nothing changes.
    for name, value in (
        ('dog_max_speed', 0.1),
        ('zones', [1.0, 1.0, 0.2, 2.0, 2.0, 0.2]),
        ('controller', 'practical'),
        ('sheep_names', ['x', 'y']),
        ('k_d', -1.0),
        ('pose_timeout', -1.0),
        ('p2', 'soon'),
    ):
        [res] = node.set_parameters([Parameter(name, value=value)])
        assert not res.successful and name in res.reason, (name, res.reason)
    assert node.params['pose_timeout'] == 0.5 and node.spec.k_d == 0.08


def test_live_changes_may_only_tighten_the_safety_limits(ros):
    """Anyone on the domain can set parameters: raising a limit above its start-up value
    (Vicon silent for a minute, 10 m/s) is refused; lowering it, and raising it back up
    to the start-up value, is accepted."""
    from rclpy.parameter import Parameter

    node = ros.add(DogController, **PARAMS)
    for name, looser in (
        ('pose_timeout', 60.0),
        ('max_linear_speed', 10.0),
        ('max_angular_speed', 50.0),
    ):
        start = node.params[name]
        [res] = node.set_parameters([Parameter(name, value=looser)])
        assert not res.successful and 'loosen' in res.reason and name in res.reason
        assert node.params[name] == start
        [res] = node.set_parameters([Parameter(name, value=start / 2)])
        assert res.successful and node.params[name] == start / 2
        [res] = node.set_parameters([Parameter(name, value=start)])
        assert res.successful


@pytest.mark.parametrize('cls_name', ['DogController', 'SheepSimulator', 'MockVicon'])
def test_misspelled_parameters_are_refused_by_name(ros, cls_name):
    from herding_ros.nodes.mock_vicon import MockVicon
    from herding_ros.nodes.sheep_simulator import SheepSimulator

    cls = {
        'DogController': DogController,
        'SheepSimulator': SheepSimulator,
        'MockVicon': MockVicon,
    }[cls_name]
    base = PARAMS if cls is DogController else {}
    with pytest.raises(ValueError, match='max_linaer_speed'):
        ros.add(cls, **base, max_linaer_speed=0.1)


def test_implausible_poses_are_dropped_and_the_dogs_stop(ros):
    """A sheep at 1e20 m, or a dog jumping 0.55 m every 10 ms (two publishers): dropped."""
    node = ros.add(DogController, **PARAMS, pose_timeout=0.2)
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(0.3, every=feed(ros))
    assert node.sheep.implausible == node.dogs.implausible == 0
    ros.advance(0.5, every=feed(ros, sheep=((1e20, 0.05), (0.65, -0.1))))
    assert node.sheep.implausible > 0
    assert cmds[-1].linear.x == 0 and cmds[-1].angular.z == 0  # s1 went stale: stopped
    flip = [0]

    def two_publishers():
        flip[0] ^= 1
        feed(ros, dog=(1.2 if flip[0] else 1.75, 0.5, math.pi))()

    ros.advance(0.5, every=two_publishers, step=0.01)
    assert node.dogs.implausible > 10


@pytest.mark.parametrize(
    'arena, option, walls',
    [
        ([-2.0, 2.0, -2.0, 2.0], 'auto', True),
        ([-2.0, 2.0, -2.0, 2.0], 'off', False),
        ([], 'auto', False),
    ],
)
def test_arena_parameter_sets_or_removes_the_walls(ros, arena, option, walls):
    node = ros.add(
        DogController,
        **PARAMS,
        controller='practical',
        dog_max_speed=0.3,
        arena=arena,
        walls=option,
    )
    assert (node.spec.arena == tuple(arena)) if arena else node.spec.arena is None
    assert ('walls' in node.controller.rows.slices) == walls
    with pytest.raises(ValueError, match='arena'):
        ros.add(DogController, **PARAMS, arena=[1.0, 0.0, 0.0, 1.0])


def test_diagnostics_carry_the_state_an_operator_reads(ros):
    node = ros.add(DogController, **PARAMS)
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    ros.advance(2.5, every=feed(ros))
    last = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert {
        'enabled',
        'loop_rate_hz',
        'overruns',
        'qp_status_counts',
        'pose_age_s.s1',
        'pose_age_s.d1',
        'rejected_poses.s2',
    } <= set(last)
    assert float(last['loop_rate_hz']) == pytest.approx(50.0, rel=0.1)  # simulated time
    assert "'solved'" in last['qp_status_counts'] and float(last['pose_age_s.d1']) < 0.1
    assert node.overruns == 0


def test_topic_templates_that_would_merge_robots_or_are_illegal_are_refused(ros):
    with pytest.raises(ValueError, match='cmd_vel_topic'):
        ros.add(DogController, **{**PARAMS, 'dog_names': ['a', 'b'], 'cmd_vel_topic': '/cmd_vel'})
    with pytest.raises(ValueError, match='pose_topic'):
        ros.add(DogController, **PARAMS, pose_topic='/vicon/pose')
    with pytest.raises(Exception, match='topic name'):
        ros.add(DogController, **PARAMS, cmd_vel_topic='/bad name/{name}')


@pytest.mark.parametrize(
    'args',
    [
        ['--params-file', '/nonexistent/params.yaml'],
        ['-p', 'cmd_vel_topic:=/bad-name/{name}'],
        ['-p', 'max_linaer_speed:=0.1'],
    ],
)
def test_bad_files_and_names_exit_2_with_one_line(args, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, '-m', 'herding_ros.nodes.dog_controller', '--ros-args', *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__('os').environ, 'PYTHONPATH': str(root)},
    )
    assert proc.returncode == 2, proc.stderr[-1500:]
    assert 'Traceback' not in proc.stderr and 'dog_controller: invalid' in proc.stderr


def test_arena_bounds_drop_poses_outside_them(ros):
    node = ros.add(DogController, **PARAMS, arena_bounds=[-1.0, 1.0, -1.0, 1.0])
    ros.advance(0.3, every=feed(ros, dog=(1.2, 0.5, math.pi)))  # the dog is outside
    assert node.dogs.implausible > 0 and node.sheep.implausible == 0
    with pytest.raises(ValueError, match='arena_bounds'):
        ros.add(DogController, **PARAMS, arena_bounds=[1.0, 0.0, 0.0])
