"""Print docs/vocabulary.md: one name per concept, from the dataclasses that hold the defaults.

    .venv/bin/python tools/vocabulary.py > docs/vocabulary.md

test/test_docs.py checks that the committed file equals this output, so the table
cannot drift from the code.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from herding_ros.control.practical import PracticalSettings
from herding_ros.control.predictive import PredictiveSettings
from herding_ros.control.registry import KINDS
from herding_ros.core.validation import span
from herding_ros.sim.scenario import Scenario

HEADER = """# Vocabulary: one name per concept

Every concept has one name in the Python API, the scenario YAML, the study config
(`--config FILE`, `--set key=value`) and the ROS parameters of `dog_controller`.
Defaults live once, in the dataclasses this table is generated from
(`.venv/bin/python tools/vocabulary.py > docs/vocabulary.md`; a test keeps it current).
ROS parameters cannot be None or nested: "off" is written `0` there, discs are flat
`[x, y, r, x, y, r, ...]` lists, and `p1`/`p2` take a number or the string `auto`.

## Controller and scenario (`ControlSpec`, `Scenario`)

`ControlSpec` is composed of the groups below (`herding_ros/control/settings.py`), `Scenario`
of those and its own (`herding_ros/sim/scenario.py`); the names stay flat. A group is a dataclass
of its own, frozen and validated by the same path (`DogLimits(dog_max_speed=-1)` is refused), and
`spec.group('team')` hands one out. "admits" is a field's range (a round bracket: that end
excluded) or its choices; every field's rule comes from its metadata (docs/core.md).

| name | meaning | unit | default | admits |
|---|---|---|---|---|
"""

ROBOT = """
## Robots and nodes (ROS parameters only)

| name | node | meaning | unit |
|---|---|---|---|
| `sheep_names`, `dog_names` | dog_controller, sheep_simulator | robot names (Vicon subjects) | |
| `pose_topic`, `cmd_vel_topic` | all | topic templates, `{name}` = robot name | |
| `pose_type` | all | `PoseStamped` or `TransformStamped` | |
| `max_linear_speed`, `max_angular_speed` | dog_controller, sheep_simulator, mock_vicon | the robot's own limits on (v, omega) of every Twist (distinct from `dog_max_speed`, the controller's cap on the offset point) | m/s, rad/s |
| `pose_timeout` | dog_controller, sheep_simulator | poses older than this stop the robots | s |
| `sim_rate` | sheep_simulator | integration and publish rate of virtual sheep | Hz |
| `mocap_rate`, `mocap_noise`, `mocap_heading_noise`, `mocap_latency`, `mocap_drop` | mock_vicon | the scenario keys of the same names (frame rate, position and heading noise, camera-to-node delay, dropped frames) | Hz, m, rad, s |
| `cmd_vel_type`, `cmd_vel_frame_id` | dog_controller, sheep_simulator | `Twist` or `TwistStamped`; a stamped command's frame | |
| `frame_id` | all | frame of the poses and markers (`map`) | |
| `start_enabled` | dog_controller, sheep_simulator | start commanding (true) or wait for `~/enable` | |
| `dog_offset_distance` | sheep_simulator | the dogs' offset point, where the sheep see them | m |
| `estimate_model` | dog_controller | the ROS name of `adaptive`: learn the sheep model from the live poses, control with it, report it in /diagnostics | |
| `estimate_rate`, `report_period` | sheep_estimator | frames per second given to the estimator; seconds between logged estimates | Hz, s |

## Renamed in this version

| old name | new name |
|---|---|
| `rate_hz` (dog_controller) | `control_rate` |
| `rate_hz` (sheep_simulator / mock_vicon) | `sim_rate` / `mocap_rate` |
| `noise_std`, `heading_noise_std`, `latency`, `drop_probability` (mock_vicon) | `mocap_noise`, `mocap_heading_noise`, `mocap_latency`, `mocap_drop` (one name per concept, as in scenarios) |
| `frame_id` default `world` (mock_vicon, sheep_simulator) | `map` (ros2-vicon-receiver's) |
| `collision_avoidance` (dog_controller) | `collision` |
| `p1: 0`, `p2: 0` (dog_controller, "choose") | `p1: auto`, `p2: auto` (the default everywhere) |
| `HerdingController(speed_limit=)` | `HerdingController.of(dog_max_speed=)` |
| `HerdingController(max_speed=)` (per-component box) | `HerdingController.of(velocity_box=)` |
| `SheepModelEstimator(window=)`, sheep_estimator `velocity_window` (frames) | `frames=`, `velocity_frames` (`window` meant frames here, seconds in `adaptive_window`) |
| `HerdingController.solve(collision_gain=(low, high))`, then `solve(collision_gains=)` | `CollisionGainWindow.window = (low, high)`, a row modifier the predictive policy owns; `collision_gain` stays one gain (the setting, the result) |
| `HerdingController(model, n, m, zones=..., dog_max_speed=..., ...)` (21 keywords) | `HerdingController(model, n, m, RowSet(...), Gains(...), QPSettings(...), modifiers, compile)`, or `HerdingController.of(model, n, m, **the same keywords)` |
| `HerdingController(rows='graph' / 'per_sheep')` | `builder='graph' / 'per_sheep'` (`rows` is the RowSet group) |
| `set_sheep_velocity_error`, `set_zone_margins`, `set_bodies`, `use_bodies`, `body_lookahead` | row modifiers `VelocityErrorMargin.update`, `ZoneMargins.update`, `BodyRows.place`, `BodyRows(lookahead)`, given to a run by `HerdingController.use` (`core/row_modifiers.py`) |
| `herding_ros.core.controller.ControlResult`, `RECOVERY_CLEARANCE`, `OCTAGON_APOTHEM` | `herding_ros.core.result.ControlResult`, `herding_ros.core.row_modifiers.RECOVERY_CLEARANCE`, `.OCTAGON_APOTHEM` |
| `herding_ros.CONTROLLERS` (the kinds' names) | `herding_ros.KINDS` (the registry itself; its keys are the names) |
| `PracticalSettings.reach = 1e9` (unbounded) | `reach = None` (0 in ROS): one way to say "no bound" |
| `max_linear_speed` as the practical controller's planning cap | `dog_max_speed` |
| study `model: {k_s, ...}` | `k_s`, `k_g`, `k_d`, `r_s` at the top level |
| `TeamNetworkSettings(latency, drop, rate)` (a copy of three ControlSpec fields) | the settings group `TeamNetworkSettings(comm_latency, comm_drop, comm_rate)`, `spec.group('team network')` |
| `ControlSpec.GROUPS` / `Scenario.GROUPS` (names by label) | `groups()`, `group_classes()`; `spec.group(label)` returns the group's dataclass, not a dict |
| `herding_ros.control.registry.discs` | `herding_ros.control.settings.discs` (beside the other parsers of settings) |
"""


def _cell(value) -> str:
    if isinstance(value, tuple):
        value = list(value)
    return '`' + (repr(value) if isinstance(value, str) else str(value)) + '`'


def _settings_table(cls) -> str:
    """One row per field of a settings dataclass, from its ``setting`` metadata."""
    rows = []
    for f in dataclasses.fields(cls):
        unit = f.metadata.get('unit')
        doc = f.metadata.get('doc', '') + (f' [{unit}]' if unit else '')
        rows.append(f'| `{f.name}` | {doc} | {_cell(f.default)} | {_admits(f)} |\n')
    return ''.join(rows)


def _admits(f: dataclasses.Field) -> str:
    """A field's range (round bracket: that end excluded) or its choices."""
    choices = f.metadata.get('choices')
    return span(f.metadata) or ('/'.join(map(str, choices)) if choices else '')


def main() -> None:
    rows = []
    by_name = {f.name: f for f in dataclasses.fields(Scenario)}
    for group, cls in Scenario.group_classes().items():
        rows.append(f'| **{group}** (`{cls.__name__}`) | | | | |')
        for f in (by_name[name] for name in cls.own_fields()):
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            admits = _admits(f)
            rows.append(
                f'| `{f.name}` | {f.metadata.get("doc", "")} | {f.metadata.get("unit", "")} '
                f'| {_cell(default)} | {admits} |'
            )
    text = HEADER + '\n'.join(rows) + '\n'
    text += (
        '\nController kinds (`controller`): '
        + '; '.join(f'`{k.name}`: {k.doc}' for k in KINDS.values())
        + '.\n'
    )
    text += (
        '\n## Practical controller (`PracticalSettings`; YAML `practical: {...}`, '
        'ROS `practical.<name>`)\n\n| name | meaning | default | admits |\n|---|---|---|---|\n'
    )
    text += _settings_table(PracticalSettings)
    text += (
        '\n## Predictive controller (`PredictiveSettings`; YAML `predictive: {...}`, '
        'ROS `predictive.<name>`)\n\n| name | meaning | default | admits |\n|---|---|---|---|\n'
    )
    text += _settings_table(PredictiveSettings)
    text += ROBOT
    sys.stdout.write(text)


if __name__ == '__main__':
    main()
