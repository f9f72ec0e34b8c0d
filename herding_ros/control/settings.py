"""The groups of settings a controller is built from, each a dataclass of its own.

``ControlSpec`` (control/registry.py) is composed of these groups and a Scenario
(sim/scenario.py) of those and its own: the names stay flat (YAML keys, ``--set``,
ROS parameters), each declared once, in the group that owns it, with what it admits
(``core.validation.setting``).  A group stands alone too, validated the same way:

    DogLimits(dog_max_speed=-1)      # ValueError: dog_max_speed must be a number in (0, 100]
    spec.group('team')               # the TeamSettings of a spec
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from herding_ros.core.barriers import TABLE, check_bounds
from herding_ros.core.controller_settings import COLLISION
from herding_ros.core.model import SheepModel
from herding_ros.core.validation import check_points, check_settings, setting

_MODEL = SheepModel()
SHEEP_MODES = ('virtual', 'robot')
WALLS = ('auto', 'on', 'off')


#: At most this many zones (and as many pens): a table holds a handful, and the rows,
#: the QP and a ROS parameter array stay small enough that a change never stalls a tick.
MAX_DISCS = 64
#: No coordinate or radius beyond this [m]: a value past it is a unit slip (mm for m) or
#: garbage (1e308 overflows h = |x - c|^2 - R^2), not a place on a herding table.
MAX_COORDINATE = 1e4


def discs(name: str, value) -> list[tuple[float, float, float]]:
    """(x, y, r) discs from nested [[x, y, r], ...] or flat [x, y, r, ...], checked."""
    if value is not None and hasattr(value, '__len__') and len(value) > 3 * MAX_DISCS:
        raise ValueError(f'{name} holds {len(value)} values: at most {MAX_DISCS} discs')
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
    if len(arr) > MAX_DISCS:
        raise ValueError(f'{name} holds {len(arr)} discs: at most {MAX_DISCS}')
    if (np.abs(arr) > MAX_COORDINATE).any():
        raise ValueError(
            f'{name} values must be within +-{MAX_COORDINATE:g} m, '
            f'got {arr[np.abs(arr).max(axis=1) > MAX_COORDINATE][0].tolist()}'
        )
    return [tuple(map(float, row)) for row in arr]


def point(name: str, value) -> tuple[float, float]:
    """One finite [x, y] on a herding table's scale (see MAX_COORDINATE)."""
    xy = tuple(check_points(name, value, 1)[0].tolist())
    if max(map(abs, xy)) > MAX_COORDINATE:
        raise ValueError(f'{name} must be within +-{MAX_COORDINATE:g} m, got {xy}')
    return xy


def switch(name: str, value) -> str:
    """'auto', 'on' or 'off'; YAML reads a bare on / off as a boolean, taken as meant."""
    if isinstance(value, (bool, np.bool_)):
        return 'on' if value else 'off'
    if value not in WALLS:
        raise ValueError(f'{name} must be one of {", ".join(WALLS)}, got {value!r}')
    return value


def mapping(name: str, value) -> dict:
    """A mapping of a kind's own settings (checked by that kind's settings class)."""
    if not isinstance(value, dict):
        raise ValueError(f'{name} must be a mapping of settings, got {value!r}')
    return value


#: A flag: true or false, not 1 or 0.
FLAG = (True, False)
#: A number above zero, or None (off, no cap: the field's doc says which; 0 in ROS).
OPTIONAL_POSITIVE = {'optional': True, 'open_lo': True}


class SettingsGroup:
    """A group of settings: its fields admitted by their metadata when it is made.

    ``LABEL`` names the group (docs/vocabulary.md lists the settings by it);
    ``groups()`` gives a composed class's groups in declaration order.
    """

    LABEL: ClassVar[str] = ''

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def own_fields(cls) -> tuple[str, ...]:
        """The fields this class declares itself (not those of the groups it is made of)."""
        declared = cls.__dict__.get('__annotations__', {})
        return tuple(f.name for f in fields(cls) if f.name in declared)

    @classmethod
    def group_classes(cls) -> dict[str, type]:
        """Label -> class of every group this class is made of, in field order."""
        return {
            c.LABEL: c
            for c in reversed(cls.__mro__)
            if issubclass(c, SettingsGroup) and c.LABEL and c.own_fields()
        }

    @classmethod
    def groups(cls) -> dict[str, tuple[str, ...]]:
        """Label -> field names of every group this class is made of, in field order."""
        return {label: c.own_fields() for label, c in cls.group_classes().items()}

    def group(self, label: str) -> 'SettingsGroup':
        """The group ``label`` of these settings, as an instance of its own class."""
        c = self.group_classes().get(label)
        if c is None:
            raise ValueError(f'no settings group {label!r}; known: {list(self.groups())}')
        return c(**{name: getattr(self, name) for name in c.own_fields()})


@dataclass(frozen=True)
class SheepModelSettings(SettingsGroup):
    """The sheep model the rows predict with: the paper's gains and goal, and the top
    speed of robot sheep."""

    LABEL: ClassVar[str] = 'sheep model'

    k_s: float = setting(_MODEL.k_s, 'sheep cohesion gain k_S', '1/s', 0.0, 1e3)
    k_g: float = setting(_MODEL.k_g, 'sheep goal gain k_G', '1/s', 0.0, 1e3)
    k_d: float = setting(_MODEL.k_d, 'sheep repulsion from dogs k_D', 'm^3/s', 0.0, 1e3)
    r_s: float = setting(_MODEL.r_s, 'sheep safety radius R_S', 'm', 1e-3, 10.0)
    goal: tuple = setting(_MODEL.goal, 'sheep goal x_G [x, y]', 'm', parse=point)
    sheep_max_speed: float | None = setting(
        None,
        "the sheep's top speed, where simulated sheep saturate (None: unbounded, the paper)",
        'm/s',
        0.0,
        100.0,
        **OPTIONAL_POSITIVE,
    )
    capped_model: bool = setting(
        False,
        "the rows' sheep model saturates at sheep_max_speed "
        "as the sheep robots do (False: the paper's unbounded model, "
        'measured better: docs/results/arena.md)',
        choices=FLAG,
    )

    @property
    def model(self) -> SheepModel:
        return SheepModel(self.k_s, self.k_g, self.k_d, self.r_s, self.goal)

    @property
    def models_sheep_cap(self) -> bool:
        """Whether the rows' sheep model saturates: asked for, and a cap to saturate at."""
        return self.capped_model and self.sheep_max_speed is not None


@dataclass(frozen=True)
class ZoneSettings(SettingsGroup):
    """Where the sheep must not go (zones) or must stay (pens)."""

    LABEL: ClassVar[str] = 'zones'

    zones: list = setting(
        None,
        'keep-out discs [[x, y, r], ...] (flat in ROS)',
        'm',
        factory=lambda: [(0.0, 0.0, 0.3)],
        parse=discs,
    )
    pens: list = setting(
        None, 'keep-in discs [[x, y, r], ...] (flat in ROS)', 'm', factory=list, parse=discs
    )


@dataclass(frozen=True)
class CollisionSettings(SettingsGroup):
    """The rows that keep bodies apart: dog-sheep, dog-dog, and the arena walls."""

    LABEL: ClassVar[str] = 'collision rows and walls'

    collision: bool = setting(COLLISION, 'dog-sheep collision rows on', choices=FLAG)
    collision_radius: float | None = setting(
        None, 'dog-sheep collision radius (None: R_S)', 'm', 0.0, 10.0, **OPTIONAL_POSITIVE
    )
    collision_bodies: str = setting(
        'auto',
        'dog-sheep collision rows between robot bodies: '
        "centres from the headings, a sheep's motion counted "
        "only where it closes on the dog (robots only; 'auto': "
        "the kind's choice: practical yes, paper no), 'on' or "
        "'off' (the paper's rows between the offset points)",
        parse=switch,
    )
    collision_lookahead: float = setting(
        0.02,
        'body rows of a robot dog: the point this far '
        'ahead of its centre stands for it, the radius '
        'grown by as much, so that its turns count (0: '
        'the centre, which moves only along the heading)',
        'm',
        0.0,
        1.0,
    )
    collision_margin: Any = setting(
        'auto',
        'clearance the collision rows keep beyond the '
        'collision radius, for what moves between a pose being '
        "captured and its command's last instant: 'auto' = "
        '(loop latency + one tick) x (dog cap + sheep cap) for '
        'robots with body rows, else 0',
        'm',
        0.0,
        1.0,
        auto=True,
    )
    dog_separation: Any = setting(
        'auto',
        'dog-dog separation rows between offset points: '
        "'auto' (robot dogs of every kind but the paper's: their "
        'bodies plus the latency margin; point dogs: off), a radius, '
        'or None (off; 0 in ROS)',
        'm',
        0.0,
        10.0,
        auto=True,
        off=0,
        open_lo=True,
    )
    walls: str = setting(
        'auto',
        "keep every dog inside the arena with wall rows: 'auto' (the "
        "kind's choice: practical yes, paper no), 'on' or 'off'",
        parse=switch,
    )
    wall_margin: float = setting(
        0.15,
        'distance the wall rows keep offset points from the '
        'walls (robot radius plus offset distance)',
        'm',
        0.0,
        1.0,
    )


@dataclass(frozen=True)
class DogLimits(SettingsGroup):
    """What a dog can do, as the controller plans it."""

    LABEL: ClassVar[str] = 'dog limits'

    dog_max_speed: float | None = setting(
        None,
        "cap on each dog's (offset point's) speed (None: unbounded, the paper)",
        'm/s',
        0.0,
        100.0,
        **OPTIONAL_POSITIVE,
    )


@dataclass(frozen=True)
class RobotSettings(SettingsGroup):
    """The robots as bodies on a table: sheep model kind, size, offset point, arena."""

    LABEL: ClassVar[str] = 'robots'

    sheep_mode: str = setting(
        'virtual',
        "'virtual': sheep are points (the paper); 'robot': "
        'unicycle robots steering their offset point, which the '
        'controller then models',
        choices=SHEEP_MODES,
    )
    robot_radius: float = setting(
        0.07,
        "a robot body's radius, kept inside the arena and "
        'apart from the other robots (Khepera IV: 140 mm across)',
        'm',
        1e-3,
        1.0,
    )
    offset_distance: float = setting(0.06, 'offset point ahead of the robot centre', 'm', 1e-3, 1.0)
    arena: Any = setting(
        TABLE,
        'the table [xmin, xmax, ymin, ymax]: robots cannot leave it (None: an unbounded plane)',
        'm',
        off=(),
        parse=check_bounds,
    )


@dataclass(frozen=True)
class AdaptiveSettings(SettingsGroup):
    """The adaptive controller: the model learnt online and the margins it keeps."""

    LABEL: ClassVar[str] = 'adaptive'

    adaptive: bool = setting(
        False,
        'learn the sheep model online from the observed poses and '
        'control with the estimate (practical; docs/estimation.md)',
        choices=FLAG,
    )
    adaptive_margin: float = setting(
        1.0,
        "adaptive: each sheep's zone rows keep it this long "
        "a time's worth of its velocity error towards the zone "
        'farther out (pens: in): observed error plus '
        'adaptive_zone_stds stds, at most half the radius',
        's',
        0.0,
        100.0,
    )
    adaptive_zone_stds: float = setting(
        2.0,
        "adaptive: the zones' velocity error counts this "
        "many stds of the sheep's predicted velocity towards "
        'the zone besides the error observed',
        '',
        0.0,
        10.0,
    )
    adaptive_collision_margin: float = setting(
        2.0,
        'adaptive: each collision row near '
        'contact gives up this many stds of the '
        "predicted sheep velocity along its pair's "
        'line, besides the error observed (robust '
        'rows, fading out beyond contact)',
        '',
        0.0,
        10.0,
    )
    adaptive_window: float = setting(
        0.2,
        'adaptive: the sheep velocities the estimator learns '
        'from are fitted over this much of the pose stream (the '
        'first estimate comes this late; at least 5 ticks)',
        's',
        0.0,
        10.0,
    )


@dataclass(frozen=True)
class TeamSettings(SettingsGroup):
    """A team of dogs that decide for themselves: whose rows they split, how long they talk."""

    LABEL: ClassVar[str] = 'team'

    team_controller: str = setting(
        'paper',
        'team kinds (distributed, allocated): the centralized kind whose rows and '
        "nominal the dogs split, 'paper' or 'practical'",
        choices=('paper', 'practical'),
    )
    team_iterations: Any = setting(
        'auto',
        'distributed: ADMM rounds per tick, each one proposal per dog on the team network '
        "('auto': 20 for each protected zone and pen where every round is exchanged, "
        'in simulation; 20 over ROS, where a process hears its teammates once a tick)',
        '',
        1,
        100000,
        integer=True,
        auto=True,
    )
    team_tolerance: float = setting(
        0.0,
        'distributed, perfect network: a tick ends its rounds once both ADMM residuals '
        'are below this (0: every round; 1e-4 about halves a run, see docs/team.md)',
        'm/s',
        0.0,
        1.0,
    )


@dataclass(frozen=True)
class TeamNetworkSettings(SettingsGroup):
    """The radio between simulated dogs (control.team.TeamNetwork): delayed, lost and
    rate-limited proposals, drawn from the loop's seed.  Over ROS the network is real."""

    LABEL: ClassVar[str] = 'team network'

    comm_latency: float = setting(0.0, 'team network: delay of each proposal', 's', 0.0, 10.0)
    comm_drop: float = setting(
        0.0, 'team network: probability that a proposal is lost', '', 0.0, 1.0, open_hi=True
    )
    comm_rate: float | None = setting(
        None,
        'team network: most proposals a dog sends per second (None: no limit; 0 in ROS)',
        'Hz',
        0.0,
        1e6,
        off=0,
        open_lo=True,
    )


@dataclass(frozen=True)
class LoopSettings(SettingsGroup):
    """The control loop: its rate and its random stream."""

    LABEL: ClassVar[str] = 'loop'

    control_rate: float = setting(50.0, 'control rate (zero-order hold)', 'Hz', 0.1, 1000.0)
    seed: int = setting(0, 'random stream of noise and drops', '', 0, 2**63 - 1, integer=True)
