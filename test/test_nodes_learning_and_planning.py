"""Nodes that learn and plan: sheep_estimator, dog_controller estimate_model and predictive."""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.parameter import Parameter

from herding_ros import SheepModel
from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.sheep_estimator import SheepEstimator
from herding_ros.sim.simulation import sheep_step

TRUE = SheepModel(k_s=0.3, k_g=1.3, k_d=0.09, r_s=0.15, goal=(0.0, 0.0))
STEP = 0.01


class Flock:
    """Three sheep following TRUE towards the goal, one dog circling them; publishes poses."""

    def __init__(self, ros):
        self.ros, self.t = ros, 0.0
        self.sheep = np.array([[1.2, 0.1], [1.35, -0.1], [1.3, 0.25]])

    def dog(self, t):
        ang = 1.0 * t
        return np.array([[1.3 + 0.7 * math.cos(ang), 0.1 + 0.7 * math.sin(ang)]])

    def __call__(self):
        for i, (x, y) in enumerate(self.sheep):
            self.ros.publish_pose(f's{i + 1}', x, y)
        ((x, y),) = self.dog(self.t)
        self.ros.publish_pose('d1', x, y, self.t + math.pi / 2)  # heading along the circle
        for k in range(5):
            t = self.t + k * STEP / 5
            u = 0.7 * np.array([[-math.sin(t), math.cos(t)]])
            self.sheep = sheep_step(TRUE, self.sheep, self.dog(t), u, STEP / 5)
        self.t += STEP


def _values(diags):
    return {kv.key: kv.value for kv in diags[-1].status[0].values}


def test_the_standalone_estimator_identifies_the_flock_and_reports_it(ros):
    node = ros.add(
        SheepEstimator,
        sheep_names=['s1', 's2', 's3'],
        dog_names=['d1'],
        offset_distance=0.001,
        report_period=1.0,
    )
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    ros.advance(4.0, every=Flock(ros), step=STEP)
    values = _values(diags)
    assert values['determined.k_g'] == 'True' and int(values['samples']) > 200
    assert float(values['k_g']) == pytest.approx(TRUE.k_g, rel=0.05)  # prior was 1.0
    assert float(values['k_s']) == pytest.approx(TRUE.k_s, rel=0.15)
    assert float(values['std.k_g']) < 0.05
    assert 'k_g 1.' in node.summary()


def test_the_standalone_estimator_waits_for_every_pose(ros):
    node = ros.add(SheepEstimator, sheep_names=['s1', 's2'], dog_names=['d1'])
    ros.advance(0.5, every=lambda: ros.publish_pose('s1', 1.0, 0.0), step=STEP)
    assert node.frames == 0 and node.estimator.model == SheepModel()


def test_the_standalone_estimator_works_without_dogs_and_says_k_d_is_unknown(ros):
    flock = Flock(ros)

    def sheep_only():
        for i, (x, y) in enumerate(flock.sheep):
            ros.publish_pose(f's{i + 1}', x, y)
        flock.sheep = sheep_step(TRUE, flock.sheep, np.zeros((0, 2)), np.zeros((0, 2)), STEP)

    node = ros.add(
        SheepEstimator, sheep_names=['s1', 's2', 's3'], dog_names=[], offset_distance=0.001
    )
    ros.advance(2.0, every=sheep_only, step=STEP)
    report = node.estimator.report()
    assert report['samples'] > 100 and not report['determined.k_d']
    assert report['k_d'] == pytest.approx(SheepModel().k_d)
    assert report['k_g'] == pytest.approx(TRUE.k_g, rel=0.05)


@pytest.mark.parametrize(
    'override, match',
    [
        ({'sheep_names': ['a', 'a']}, 'sheep_names'),
        ({'dog_names': ['sheep1']}, 'dog_names'),
        ({'estimate_rate': 0.0}, 'estimate_rate'),
        ({'k_g': -1.0}, 'k_g'),
        ({'sheep_mode': 'horse'}, 'sheep_mode'),
        ({'estimat_rate': 5.0}, 'estimat_rate'),
        ({'velocity_frames': 4}, 'velocity_frames'),
        ({'velocity_frames': 12}, 'velocity_frames'),
    ],
)
def test_bad_estimator_parameters_are_refused_by_name(ros, override, match):
    with pytest.raises(Exception, match=match):
        ros.add(SheepEstimator, **override)


CONTROL = dict(
    sheep_names=['s1', 's2', 's3'],
    dog_names=['d1'],
    zones=[0.0, 0.0, 0.3],
    goal=[0.0, 0.0],
    control_rate=50.0,
    controller='practical',
    dog_max_speed=0.5,
    max_linear_speed=0.5,
    p1=3.0,
    p2=3.0,
    offset_distance=0.001,
)


def test_estimate_model_runs_the_adaptive_controller_and_diagnoses_the_estimate(ros):
    node = ros.add(DogController, estimate_model=True, **CONTROL)
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(3.0, every=Flock(ros), step=STEP)
    assert node.spec.adaptive and cmds
    values = _values(diags)
    assert {
        'estimate.k_g',
        'estimate.std.k_g',
        'estimate.determined.k_d',
        'estimate.margin_m',
    } <= set(values)
    assert float(values['estimate.k_g']) == pytest.approx(TRUE.k_g, rel=0.1)
    assert node.controller.model.k_g == pytest.approx(TRUE.k_g, rel=0.1)  # used, not just shown
    result = node.set_parameters([Parameter('estimate_model', value=False)])[0]
    assert not result.successful and 'read-only' in result.reason


def test_a_live_change_keeps_the_estimate_unless_the_sheep_speed_cap_changes(ros):
    """What was learnt survives a live change of the controller's settings; a new sheep
    speed cap changes which frames the fit may use, so the estimator starts again."""
    node = ros.add(DogController, estimate_model=True, **CONTROL)
    ros.advance(1.0, every=Flock(ros), step=STEP)
    learnt = node.policy.estimator
    assert learnt.samples > 0 and learnt.max_speed is None
    assert node.set_parameters([Parameter('gamma', value=4.0)])[0].successful
    ros.advance(0.1, every=Flock(ros), step=STEP)
    assert node.policy.estimator is learnt
    assert node.set_parameters([Parameter('sheep_max_speed', value=0.3)])[0].successful
    ros.advance(0.1, every=Flock(ros), step=STEP)
    assert node.policy.estimator is not learnt and node.policy.estimator.max_speed == 0.3


def test_without_estimate_model_there_is_no_estimate(ros):
    node = ros.add(DogController, **CONTROL)
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    ros.advance(1.5, every=Flock(ros), step=STEP)
    assert not node.spec.adaptive
    assert not any(k.startswith('estimate.') for k in _values(diags))


def test_estimate_model_with_a_kind_that_cannot_adapt_is_refused(ros):
    with pytest.raises(ValueError, match='cannot adapt'):
        ros.add(
            DogController,
            estimate_model=True,
            **{**CONTROL, 'controller': 'paper', 'dog_max_speed': 0.0},
        )


def test_the_predictive_controller_runs_in_the_node_and_reports_its_plans(ros):
    node = ros.add(DogController, **{**CONTROL, 'controller': 'predictive'})
    diags = ros.collect(DiagnosticArray, '/diagnostics')
    cmds = ros.collect(Twist, '/d1/cmd_vel')
    ros.advance(1.5, every=Flock(ros), step=STEP)
    values = _values(diags)
    assert values['plan_status'] in ('planned', 'plan_timeout', 'plan_failed')
    gain = float(values['collision_gain'])
    assert node.controller.gamma <= gain <= node.policy.planner.settings.collision_gain
    assert sum(node.plan_counts.values()) > 40 and cmds
    assert all(math.isfinite(c.linear.x) and math.isfinite(c.angular.z) for c in cmds)
    assert abs(max(c.linear.x for c in cmds)) <= 0.5 + 1e-9
