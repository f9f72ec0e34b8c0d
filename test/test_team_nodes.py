"""A team of dog_controller processes: each commands its own dog, hears its teammates on
the team topic, defends without a silent one and stops its own robot when it ends."""

import math

import pytest
from geometry_msgs.msg import Twist, TwistStamped
from test_dog_controller import PARAMS

from herding_ros.nodes.dog_controller import DogController

TEAM = {
    **PARAMS,  # dog_controller's test parameters, with two dogs of a team kind
    'dog_names': ['d1', 'd2'],
    'controller': 'distributed',
    'dog_max_speed': 0.3,
    'team_controller': 'practical',
    'team_timeout': 0.2,
}


def feed(ros):
    def publish():
        ros.publish_pose('s1', 0.6, 0.05)
        ros.publish_pose('s2', 0.65, -0.1)
        ros.publish_pose('d1', 1.2, 0.5, math.pi)
        ros.publish_pose('d2', 1.1, -0.6, math.pi)

    return publish


@pytest.mark.parametrize('kind', ['distributed', 'allocated'])
def test_one_process_per_dog_commands_its_own_and_hears_the_other(ros, kind):
    one = ros.add(
        DogController, namespace='d1', **{**TEAM, 'controller': kind}, controlled_dogs=['d1']
    )
    two = ros.add(
        DogController, namespace='d2', **{**TEAM, 'controller': kind}, controlled_dogs=['d2']
    )
    d1, d2 = ros.collect(Twist, '/d1/cmd_vel'), ros.collect(Twist, '/d2/cmd_vel')
    team = ros.collect(TwistStamped, '/herding/team')
    assert ros.advance(2.0, until=lambda: len(d1) > 20 and len(d2) > 20, every=feed(ros))
    assert one.own_names == ['d1'] and two.own_names == ['d2']
    assert {m.header.frame_id for m in team} == {'d1', 'd2'}
    assert one.team.lost == set() and two.team.lost == set()  # each hears the other
    assert any(c.linear.x != 0 for c in d1) and any(c.linear.x != 0 for c in d2)


def test_a_silent_teammate_is_lost_and_the_other_defends_alone(ros):
    one = ros.add(DogController, namespace='d1', **TEAM, controlled_dogs=['d1'])
    two = ros.add(DogController, namespace='d2', **TEAM, controlled_dogs=['d2'])
    d1, d2 = ros.collect(Twist, '/d1/cmd_vel'), ros.collect(Twist, '/d2/cmd_vel')
    assert ros.advance(2.0, until=lambda: one.team.lost == set() and len(d1) > 10, every=feed(ros))
    two.on_shutdown()  # the process of d2 ends: its robot gets its zero
    ros.drain()
    assert d2[-1].linear.x == 0.0 and d2[-1].angular.z == 0.0
    ros.remove(two)
    before = len(d1)
    assert ros.advance(2.0, until=lambda: one.team.lost == {1}, every=feed(ros))
    assert ros.advance(1.0, until=lambda: len(d1) > before + 20, every=feed(ros))
    assert one.policy.lost == {1}
    assert one.status()['lost_teammates'] == ['d2'] and one.status()['commands'] == ['d1']
    assert all(math.isfinite(c.linear.x) for c in d1[before:])
    assert any(c.linear.x != 0 for c in d1[before:])  # d1 keeps defending


def test_controlled_dogs_must_be_in_dog_names(ros):
    with pytest.raises(ValueError, match="controlled_dogs names 'd9'"):
        ros.add(DogController, **TEAM, controlled_dogs=['d9'])
    with pytest.raises(ValueError, match='repeats'):
        ros.add(DogController, **TEAM, controlled_dogs=['d1', 'd1'])
