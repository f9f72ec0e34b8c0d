"""Scenarios: every number of an arena run in one validated place, loaded from YAML.

A scenario fixes the sheep model, the zones and pens, initial positions, the loop
(controller rate, sheep sub-steps, duration) and the controller's options.  The
same object drives ``herding_sim``, the tests and the Monte Carlo study.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from herding_ros.barriers import Pen, ProtectedZone
from herding_ros.model import SheepModel
from herding_ros.validation import check_nonnegative, check_points, check_positive

CONTROLLERS = ('paper', 'practical', 'parked')


def _discs(name: str, value) -> list[tuple[float, float, float]]:
    arr = np.asarray(value if value is not None else [], dtype=float)
    if arr.size == 0:
        return []
    if arr.ndim == 1:
        if arr.size % 3:
            raise ValueError(f'{name} must be [x, y, r] triples, got {arr.size} numbers')
        arr = arr.reshape(-1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.isfinite(arr).all():
        raise ValueError(f'{name} must be a list of finite [x, y, r], got {value!r}')
    if (arr[:, 2] <= 0).any():
        raise ValueError(f'{name} radii must be > 0, got {arr[:, 2].tolist()}')
    return [tuple(map(float, row)) for row in arr]


@dataclass
class Scenario:
    """One arena run.  Units: metres, seconds, radians."""

    name: str = 'scenario'
    k_s: float = 0.3
    k_g: float = 1.0
    k_d: float = 0.08
    r_s: float = 0.15
    goal: tuple[float, float] = (0.0, 0.0)
    zones: list = field(default_factory=lambda: [(0.0, 0.0, 0.3)])
    pens: list = field(default_factory=list)
    sheep: Any = None
    dogs: Any = None
    duration: float = 20.0
    control_rate: float = 50.0
    substeps: int = 10
    p1: float | str = 'auto'
    p2: float | str = 'auto'
    gamma: float = 5.0
    collision: bool = True
    collision_radius: float | None = None
    dog_max_speed: float | None = None
    controller: str = 'paper'
    offset_distance: float = 0.06
    dog_separation: float | None = None
    practical: dict = field(default_factory=dict)   # PracticalSettings overrides

    def __post_init__(self) -> None:
        for name in ('k_s', 'k_g', 'k_d'):
            check_nonnegative(name, getattr(self, name))
        for name in ('r_s', 'duration', 'control_rate', 'gamma', 'offset_distance'):
            check_positive(name, getattr(self, name))
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f'substeps must be a positive integer, got {self.substeps!r}')
        self.substeps = int(self.substeps)
        for name in ('p1', 'p2'):
            value = getattr(self, name)
            if value != 'auto':
                setattr(self, name, check_positive(name, value))
        for name in ('dog_max_speed', 'collision_radius', 'dog_separation'):
            if getattr(self, name) is not None:
                setattr(self, name, check_positive(name, getattr(self, name)))
        if self.controller not in CONTROLLERS:
            raise ValueError(f'controller must be one of {CONTROLLERS}, got {self.controller!r}')
        self.zones = _discs('zones', self.zones)
        self.pens = _discs('pens', self.pens)
        self.goal = tuple(check_points('goal', self.goal, 1)[0].tolist())
        self.sheep = check_points('sheep', self.sheep)
        self.dogs = check_points('dogs', self.dogs)
        self.collision = bool(self.collision)
        if not isinstance(self.practical, dict):
            raise ValueError(f'practical must be a mapping of settings, got {self.practical!r}')
        self.practical_settings      # validates the keys now, not mid-run

    @property
    def practical_settings(self):
        """The PracticalSettings this scenario asks for (defaults plus ``practical``)."""
        from herding_ros.practical import PracticalSettings  # noqa: PLC0415
        return PracticalSettings.from_dict(self.practical)

    @property
    def ticks(self) -> int:
        """Control ticks in one run (duration x control rate, rounded)."""
        return int(round(self.duration * self.control_rate))

    @property
    def model(self) -> SheepModel:
        return SheepModel(self.k_s, self.k_g, self.k_d, self.r_s, self.goal)

    @property
    def zone_objects(self) -> list[ProtectedZone]:
        return [ProtectedZone((x, y), r) for x, y, r in self.zones]

    @property
    def pen_objects(self) -> list[Pen]:
        return [Pen((x, y), r) for x, y, r in self.pens]

    def with_(self, **changes) -> 'Scenario':
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d['sheep'] = np.asarray(self.sheep).tolist()
        d['dogs'] = np.asarray(self.dogs).tolist()
        d['goal'] = list(self.goal)
        d['zones'] = [list(z) for z in self.zones]
        d['pens'] = [list(z) for z in self.pens]
        return d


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
        data = yaml.safe_load(fh)
    return scenario_from_dict(data or {}, str(path))


def config_dir() -> Path:
    """The package's config folder: the installed share/ copy or the source tree's."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent / 'config']
    try:
        from ament_index_python.packages import get_package_share_directory  # noqa: PLC0415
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
