"""Launch and params files: they parse, name what exists, and start their nodes."""

import re
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist

from herding_ros.nodes.dog_controller import DogController
from herding_ros.nodes.mock_vicon import MockVicon
from herding_ros.nodes.sheep_simulator import SheepSimulator

ROOT = Path(__file__).resolve().parents[1]
NODES = {
    'dog_controller': DogController,
    'mock_vicon': MockVicon,
    'sheep_simulator': SheepSimulator,
}
PARAMS_FILES = sorted(
    p for p in (ROOT / 'config').glob('*.yaml') if '/**' in (yaml.safe_load(p.read_text()) or {})
)


def _executables() -> set[str]:
    text = (ROOT / 'setup.py').read_text()
    return set(re.findall(r"'(\w+) = \{PACKAGE\}", text))


def _flat(values: dict, prefix: str = '') -> dict:
    """ros__parameters as dotted names (a nested map is a namespace of parameters)."""
    out = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(_flat(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out


@pytest.mark.parametrize(
    'path', sorted((ROOT / 'launch').glob('*.launch.yaml')), ids=lambda p: p.name
)
def test_launch_files_parse_and_name_what_exists(path):
    doc = yaml.safe_load(path.read_text())
    entries = doc['launch']
    nodes = [e['node'] for e in entries if 'node' in e]
    assert nodes, path.name
    for node in nodes:
        assert node['pkg'] == 'herding_ros' and node['exec'] in _executables(), node
        for param in node.get('param', []):
            if 'from' in param:
                target = param['from'].replace('$(find-pkg-share herding_ros)', str(ROOT))
                if '$(' not in target:
                    assert Path(target).is_file(), target
    args = {e['arg']['name']: e['arg'].get('default') for e in entries if 'arg' in e}
    for a in args.values():
        if a and a.startswith('$(find-pkg-share herding_ros)'):
            assert Path(a.replace('$(find-pkg-share herding_ros)', str(ROOT))).is_file(), a


def test_there_are_params_files_for_every_node():
    assert {p.stem for p in PARAMS_FILES} == set(NODES)


@pytest.mark.parametrize('path', PARAMS_FILES, ids=lambda p: p.name)
def test_every_params_file_starts_its_node(ros, path):
    values = _flat(yaml.safe_load(path.read_text())['/**']['ros__parameters'])
    node = ros.add(NODES[path.stem], **values)
    assert node.get_name() == path.stem


def test_a_namespace_moves_every_relative_topic(ros):
    node = ros.add(
        DogController,
        namespace='arena1',
        sheep_names=['s1'],
        dog_names=['d1'],
        pose_topic='vicon/{name}/{name}',
        cmd_vel_topic='{name}/cmd_vel',
        zones=[0.0, 0.0, 0.3],
        p1=3.0,
        p2=3.0,
    )
    assert node.get_fully_qualified_name() == '/arena1/dog_controller'
    cmds = ros.collect(Twist, '/arena1/d1/cmd_vel')
    from geometry_msgs.msg import PoseStamped

    from herding_ros.nodes.messages import pose_msg

    def publish():
        stamp = ros.node.get_clock().now().to_msg()
        ros.publish(
            PoseStamped,
            '/arena1/vicon/s1/s1',
            pose_msg('PoseStamped', 0.35, 0.02, 0.0, stamp, 'world'),
        )
        ros.publish(
            PoseStamped,
            '/arena1/vicon/d1/d1',
            pose_msg('PoseStamped', 0.9, 0.3, 3.14, stamp, 'world'),
        )

    assert ros.advance(
        1.0, until=lambda: any(c.linear.x or c.angular.z for c in cmds), every=publish
    )
    names = dict(node.get_publisher_names_and_types_by_node('dog_controller', '/arena1'))
    assert '/arena1/herding/markers' in names and '/arena1/d1/cmd_vel' in names
