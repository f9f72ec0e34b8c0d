"""Scenarios: every number of an arena run in one validated place, loaded from YAML.

A scenario fixes the sheep model, the zones and pens, initial positions, the loop
(controller rate, sheep sub-steps, duration) and the controller's options.  The
same object drives ``herding_sim``, the tests and the Monte Carlo study.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml

from herding_ros.control.registry import ControlSpec, build_controller, make_policy
from herding_ros.control.settings import OPTIONAL_POSITIVE, SettingsGroup
from herding_ros.core.barriers import Pen, ProtectedZone
from herding_ros.core.validation import check_points, setting

DOG_MODES = ('point', 'robot')
#: Work one run may ask for: control ticks, and ticks x physics sub-steps.  Far beyond
#: any study (30 s at 50 Hz x 5 sub-steps is 7,500 steps), close enough that a typo in
#: duration, control_rate or substeps is refused instead of hanging a study.
MAX_TICKS = 1_000_000
MAX_PHYSICS_STEPS = 10_000_000

#: Characters a scenario name may hold: it names output files, so no path separators.
_NAME = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')


def file_name(name: str, value) -> str:
    """A name that can name output files: letters, digits and _.-, no path separators."""
    if not isinstance(value, str) or not _NAME.match(value):
        raise ValueError(f'{name} must be letters, digits and _.- (it names files), got {value!r}')
    return value


@dataclass(frozen=True)
class StartSettings(SettingsGroup):
    """Where one run starts: its name and every robot's first position."""

    LABEL: ClassVar[str] = 'start'

    name: str = setting(
        'scenario', 'scenario name (names output files: letters, digits, _.-)', parse=file_name
    )
    sheep: Any = setting(None, 'initial sheep positions [[x, y], ...]', 'm', parse=check_points)
    dogs: Any = setting(
        None, 'initial dog (offset point) positions [[x, y], ...]', 'm', parse=check_points
    )


@dataclass(frozen=True)
class WheelSettings(SettingsGroup):
    """The dogs as they drive (docs/hardware.md); the defaults are the paper's ideal agents."""

    LABEL: ClassVar[str] = 'wheels'

    dog_mode: str = setting(
        'point',
        "'point': dogs are single integrators (the paper); "
        "'robot': differential-drive unicycles through the offset point",
        choices=DOG_MODES,
    )
    wheel_base: float = setting(0.1054, 'distance between the wheels (Khepera IV)', 'm', 1e-3, 10.0)
    wheel_max_speed: float = setting(
        1.0, "each wheel's top speed (Khepera IV: about 1 m/s)", 'm/s', 1e-3, 100.0
    )
    max_acceleration: float | None = setting(
        None,
        "each wheel's acceleration limit (None: instant)",
        'm/s^2',
        0.0,
        1e3,
        **OPTIONAL_POSITIVE,
    )


@dataclass(frozen=True)
class SensingSettings(SettingsGroup):
    """The motion capture as the controller receives it (mock_vicon takes these)."""

    LABEL: ClassVar[str] = 'sensing'

    mocap_rate: float = setting(100.0, 'motion-capture frame rate', 'Hz', 1.0, 10000.0)
    mocap_noise: float = setting(0.0, 'motion-capture position noise (std per axis)', 'm', 0.0, 1.0)
    mocap_heading_noise: float = setting(0.0, 'motion-capture heading noise (std)', 'rad', 0.0, 3.2)
    mocap_latency: float = setting(0.0, 'motion capture to controller delay', 's', 0.0, 10.0)
    mocap_drop: float = setting(0.0, 'probability that a robot misses a frame', '', 0.0, 1.0)


@dataclass(frozen=True)
class CommandSettings(SettingsGroup):
    """The link from the controller to the wheels."""

    LABEL: ClassVar[str] = 'commands'

    cmd_latency: float = setting(0.0, 'command to wheels delay', 's', 0.0, 10.0)
    cmd_drop: float = setting(
        0.0, 'probability that a command is lost (the robot keeps the last one)', '', 0.0, 1.0
    )


@dataclass(frozen=True)
class RunSettings(SettingsGroup):
    """How long one run lasts, how finely it is simulated, when it counts as won."""

    LABEL: ClassVar[str] = 'run'

    duration: float = setting(20.0, 'simulated time of one run', 's', 1e-3, 1e6)
    substeps: int = setting(
        10, 'RK4 sub-steps of the sheep per control tick', '', 1, 1000, integer=True
    )
    recovery_limit: float = setting(
        15.0,
        'a run whose sheep start on the wrong side of a '
        'disc succeeds if all are out within this time and then '
        'held',
        's',
        0.0,
        1e6,
    )


@dataclass(frozen=True)
class Scenario(
    RunSettings, CommandSettings, SensingSettings, WheelSettings, ControlSpec, StartSettings
):
    """One arena run: a ControlSpec plus its start, its robots' drive, its sensing and
    command link, and its length.  Units: m, s, rad."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.ticks > MAX_TICKS or self.ticks * self.substeps > MAX_PHYSICS_STEPS:
            raise ValueError(
                f'duration {self.duration:g} s x control_rate '
                f'{self.control_rate:g} Hz x substeps {self.substeps} is more work '
                f'than one run may take ({MAX_TICKS:,} ticks, '
                f'{MAX_PHYSICS_STEPS:,} physics steps)'
            )

    @property
    def ideal(self) -> bool:
        """True for the paper's agents: point dogs, virtual uncapped sheep, perfect sensing,
        no walls (the exact single-integrator loop of ``simulate``)."""
        return (
            self.dog_mode == 'point'
            and self.sheep_mode == 'virtual'
            and self.sheep_max_speed is None
            and self.arena is None
            and not any(
                getattr(self, k)
                for k in (
                    'mocap_noise',
                    'mocap_heading_noise',
                    'mocap_latency',
                    'mocap_drop',
                    'cmd_latency',
                    'cmd_drop',
                )
            )
        )

    @property
    def drives_robots(self) -> bool:
        """Robot dogs or robot sheep: bodies and delays are real (``ideal`` agents are points)."""
        return self.dog_mode == 'robot' or self.sheep_mode == 'robot'

    @property
    def robot_dogs(self) -> bool:
        return self.dog_mode == 'robot'

    @property
    def sheep_reach(self) -> float:
        """Centre distance within which a sheep robot does not drive towards another body:
        two bodies, plus what the sheep and what it meets (each at the sheep cap) can
        close over the loop's latency and one held tick."""
        return 2.0 * self.robot_radius + self.closing_distance(2.0 * (self.sheep_max_speed or 0.0))

    @property
    def loop_latency(self) -> float:
        """The simulated loop's pose-to-wheel delay: motion capture plus command link."""
        return self.mocap_latency + self.cmd_latency

    @property
    def ticks(self) -> int:
        """Control ticks in one run (duration x control rate, rounded)."""
        return int(round(self.duration * self.control_rate))

    @property
    def zone_objects(self) -> list[ProtectedZone]:
        return [ProtectedZone((x, y), r) for x, y, r in self.zones]

    @property
    def pen_objects(self) -> list[Pen]:
        return [Pen((x, y), r) for x, y, r in self.pens]

    def build_controller(self, compile: str | bool = 'auto'):
        """The HerdingController this scenario's controller uses (None: no QP), sized by it."""
        return build_controller(self, len(self.sheep), len(self.dogs), compile)

    def policy(self, controller=None):
        """The per-tick policy of this scenario's controller, 'auto' gains chosen at t = 0.

        ``controller`` (from ``build_controller``, maybe of an earlier run of the same
        size) is reconfigured for this scenario instead of building a new one.
        """
        return make_policy(self, self.sheep, self.dogs, controller)

    def with_(self, **changes) -> 'Scenario':
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def with_sets(self, sets) -> 'Scenario':
        """A copy with ``--set key=value`` texts applied, nested keys merged key by key
        (``practical.core_zone=goal`` keeps the other practical settings): the one
        reading of ``--set`` that herding_sim and the study share."""
        changes: dict = {}
        for text in sets:
            changes = deep_merge(changes, parse_set(text))
        names = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f'--set: unknown scenario keys {unknown}')
        for key, value in changes.items():
            current = getattr(self, key)
            if isinstance(value, dict) and isinstance(current, dict):
                changes[key] = deep_merge(current, value)
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d['sheep'] = np.asarray(self.sheep).tolist()
        d['dogs'] = np.asarray(self.dogs).tolist()
        d['goal'] = list(self.goal)
        d['zones'] = [list(z) for z in self.zones]
        d['pens'] = [list(z) for z in self.pens]
        return d


def deep_merge(base: dict, update: dict) -> dict:
    """``base`` with ``update`` merged in: nested mappings key by key, the rest replaced."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, and floats written without a point (``1e-4``): YAML 1.2
    reads them as numbers, PyYAML's YAML 1.1 as strings, which a setting then refuses."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'),
)


def read_yaml(stream):
    """YAML as every settings file and ``--set`` value is read (see ``_Loader``)."""
    return yaml.load(stream, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass


def parse_set(text: str) -> dict:
    """``a.b=value`` -> {'a': {'b': value}}; the value is read as YAML (numbers, null, lists)."""
    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ValueError(f'--set needs key=value, got {text!r}')
    try:
        value = read_yaml(raw)
    except yaml.YAMLError as exc:
        raise ValueError(f'--set {key}: cannot read {raw!r} ({exc.problem})') from None
    for part in reversed(key.strip().split('.')):
        value = {part: value}
    return value


def scenario_from_dict(data: dict, source: str = 'scenario') -> Scenario:
    """Build a Scenario from a mapping, rejecting unknown keys by name."""
    if not isinstance(data, dict):
        raise ValueError(f'{source}: expected a mapping of scenario fields')
    known = {f.name for f in fields(Scenario)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f'{source}: unknown scenario keys {unknown}; known: {sorted(known)}')
    return Scenario(**data)


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario YAML file (see config/arena.yaml)."""
    path = Path(path)
    with path.open() as fh:
        data = read_yaml(fh)
    return scenario_from_dict(data or {}, str(path))


def config_dir() -> Path:
    """The package's config folder: the installed share/ copy or the source tree's."""
    here = Path(__file__).resolve().parent
    candidates = [here.parents[1] / 'config']
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(0, Path(get_package_share_directory('herding_ros')) / 'config')
    except Exception:  # noqa: BLE001 - not a ROS install, or package not indexed
        pass
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[-1]


def default_arena() -> Scenario:
    """The embedded default scenario (herding_ros/default_arena.yaml = config/arena.yaml)."""
    return load_scenario(Path(__file__).resolve().parent / 'default_arena.yaml')
