"""Controller kinds by name, and ``ControlSpec``: the numbers every controller is built from.

``ControlSpec`` holds one name and one default per concept (the vocabulary table in
docs/vocabulary.md is generated from the metadata here).  A scenario extends it
with an initial state and a duration; dog_controller declares one ROS parameter
per field.  ``KINDS`` is the only place that knows which controllers exist:

    spec = ControlSpec(controller='practical', dog_max_speed=0.5)
    policy = make_policy(spec, sheep_xy, dog_xy)
    result = policy(sheep_xy, dog_xy)         # a ControlResult, whatever the kind

A kind with a QP builds its HerdingController once per problem size
(``build_controller``); ``configure`` then applies everything a run may change
(model, zone positions, p1/p2), so one compiled controller serves many runs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable, ClassVar

import numpy as np

from herding_ros.control.adaptive import AdaptivePolicy
from herding_ros.control.paper import PaperPolicy, paper_controller, paper_geometry
from herding_ros.control.parked import ParkedPolicy
from herding_ros.control.practical import (
    PracticalPolicy,
    PracticalSettings,
    practical_controller,
    practical_geometry,
)
from herding_ros.control.predictive import (
    PredictivePolicy,
    PredictiveSettings,
    predictive_controller,
)
from herding_ros.control.team import (
    AllocatedPolicy,
    DistributedPolicy,
    TeamNetwork,
    TeamNetworkSettings,
)
from herding_ros.core.barriers import TABLE, ArenaWalls, check_bounds
from herding_ros.core.controller import HerdingController
from herding_ros.core.controller_settings import COLLISION, GAMMA
from herding_ros.core.design import choose_p1_p2
from herding_ros.core.model import SheepModel
from herding_ros.core.row_modifiers import BodyRows, RecoveryRows, RowModifier
from herding_ros.core.validation import (
    check_points,
    check_settings,
    setting,
)

_MODEL = SheepModel()
SHEEP_MODES = ('virtual', 'robot')
WALLS = ('auto', 'on', 'off')


#: ControlSpec and Scenario fields are settings (core/validation.py): one validation path.
_field = setting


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


def _kind_name(name: str, value) -> str:
    return kind(value).name


#: A flag: true or false, not 1 or 0.
FLAG = (True, False)
#: A number above zero, or None (off, no cap: the field's doc says which; 0 in ROS).
OPTIONAL_POSITIVE = {'optional': True, 'open_lo': True}


@dataclass
class ControlSpec:
    """What a dog controller needs to know, independent of ROS and of any one run.

    Units: metres, seconds, radians.  ``None`` means "off" (ROS parameters write 0).
    """

    k_s: float = _field(_MODEL.k_s, 'sheep cohesion gain k_S', '1/s', 0.0, 1e3)
    k_g: float = _field(_MODEL.k_g, 'sheep goal gain k_G', '1/s', 0.0, 1e3)
    k_d: float = _field(_MODEL.k_d, 'sheep repulsion from dogs k_D', 'm^3/s', 0.0, 1e3)
    r_s: float = _field(_MODEL.r_s, 'sheep safety radius R_S', 'm', 1e-3, 10.0)
    goal: tuple = _field(_MODEL.goal, 'sheep goal x_G [x, y]', 'm', parse=point)
    zones: list = _field(
        None,
        'keep-out discs [[x, y, r], ...] (flat in ROS)',
        'm',
        factory=lambda: [(0.0, 0.0, 0.3)],
        parse=discs,
    )
    pens: list = _field(
        None, 'keep-in discs [[x, y, r], ...] (flat in ROS)', 'm', factory=list, parse=discs
    )
    controller: str = _field(
        'paper', 'controller kind, one of the registry (KINDS below)', parse=_kind_name
    )
    control_rate: float = _field(50.0, 'control rate (zero-order hold)', 'Hz', 0.1, 1000.0)
    p1: Any = _field(
        'auto',
        "barrier pole p1, condition (8); 'auto': chosen from the first poses",
        '1/s',
        0.0,
        1e3,
        auto=True,
        open_lo=True,
    )
    p2: Any = _field(
        'auto',
        "barrier pole p2, condition (11); 'auto': chosen from the first poses",
        '1/s',
        0.0,
        1e3,
        auto=True,
        open_lo=True,
    )
    gamma: float = _field(GAMMA, 'collision barrier gain gamma', '1/s', 1e-6, 1e3)
    collision: bool = _field(COLLISION, 'dog-sheep collision rows on', choices=FLAG)
    collision_radius: float | None = _field(
        None, 'dog-sheep collision radius (None: R_S)', 'm', 0.0, 10.0, **OPTIONAL_POSITIVE
    )
    dog_separation: Any = _field(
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
    robot_radius: float = _field(
        0.07,
        "a robot body's radius, kept inside the arena and "
        'apart from the other robots (Khepera IV: 140 mm across)',
        'm',
        1e-3,
        1.0,
    )
    dog_max_speed: float | None = _field(
        None,
        "cap on each dog's (offset point's) speed (None: unbounded, the paper)",
        'm/s',
        0.0,
        100.0,
        **OPTIONAL_POSITIVE,
    )
    offset_distance: float = _field(0.06, 'offset point ahead of the robot centre', 'm', 1e-3, 1.0)
    sheep_mode: str = _field(
        'virtual',
        "'virtual': sheep are points (the paper); 'robot': "
        'unicycle robots steering their offset point, which the '
        'controller then models',
        choices=SHEEP_MODES,
    )
    sheep_max_speed: float | None = _field(
        None,
        "the sheep's top speed, where simulated sheep saturate (None: unbounded, the paper)",
        'm/s',
        0.0,
        100.0,
        **OPTIONAL_POSITIVE,
    )
    capped_model: bool = _field(
        False,
        "the rows' sheep model saturates at sheep_max_speed "
        "as the sheep robots do (False: the paper's unbounded model, "
        'measured better: docs/results/arena.md)',
        choices=FLAG,
    )
    arena: Any = _field(
        TABLE,
        'the table [xmin, xmax, ymin, ymax]: robots cannot leave it (None: an unbounded plane)',
        'm',
        off=(),
        parse=check_bounds,
    )
    walls: str = _field(
        'auto',
        "keep every dog inside the arena with wall rows: 'auto' (the "
        "kind's choice: practical yes, paper no), 'on' or 'off'",
        parse=switch,
    )
    collision_bodies: str = _field(
        'auto',
        'dog-sheep collision rows between robot bodies: '
        "centres from the headings, a sheep's motion counted "
        "only where it closes on the dog (robots only; 'auto': "
        "the kind's choice: practical yes, paper no), 'on' or "
        "'off' (the paper's rows between the offset points)",
        parse=switch,
    )
    collision_lookahead: float = _field(
        0.02,
        'body rows of a robot dog: the point this far '
        'ahead of its centre stands for it, the radius '
        'grown by as much, so that its turns count (0: '
        'the centre, which moves only along the heading)',
        'm',
        0.0,
        1.0,
    )
    collision_margin: Any = _field(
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
    wall_margin: float = _field(
        0.15,
        'distance the wall rows keep offset points from the '
        'walls (robot radius plus offset distance)',
        'm',
        0.0,
        1.0,
    )
    practical: dict = _field(
        None,
        'practical controller settings (PracticalSettings fields)',
        factory=dict,
        parse=mapping,
    )
    predictive: dict = _field(
        None,
        'predictive controller settings (PredictiveSettings fields)',
        factory=dict,
        parse=mapping,
    )
    adaptive: bool = _field(
        False,
        'learn the sheep model online from the observed poses and '
        'control with the estimate (practical; docs/estimation.md)',
        choices=FLAG,
    )
    adaptive_margin: float = _field(
        1.0,
        "adaptive: each sheep's zone rows keep it this long "
        "a time's worth of its velocity error towards the zone "
        'farther out (pens: in): observed error plus '
        'adaptive_zone_stds stds, at most half the radius',
        's',
        0.0,
        100.0,
    )
    adaptive_zone_stds: float = _field(
        2.0,
        "adaptive: the zones' velocity error counts this "
        "many stds of the sheep's predicted velocity towards "
        'the zone besides the error observed',
        '',
        0.0,
        10.0,
    )
    adaptive_collision_margin: float = _field(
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
    adaptive_window: float = _field(
        0.2,
        'adaptive: the sheep velocities the estimator learns '
        'from are fitted over this much of the pose stream (the '
        'first estimate comes this late; at least 5 ticks)',
        's',
        0.0,
        10.0,
    )

    team_controller: str = _field(
        'paper',
        'team kinds (distributed, allocated): the centralized kind whose rows and '
        "nominal the dogs split, 'paper' or 'practical'",
        choices=('paper', 'practical'),
    )
    team_iterations: int = _field(
        20,
        'distributed: ADMM rounds per tick, each one proposal per dog on the team network',
        '',
        1,
        100000,
        integer=True,
    )
    team_tolerance: float = _field(
        0.0,
        'distributed, perfect network: a tick ends its rounds once both ADMM residuals '
        'are below this (0: every round; 1e-4 about halves a run, see docs/team.md)',
        'm/s',
        0.0,
        1.0,
    )
    comm_latency: float = _field(0.0, 'team network: delay of each proposal', 's', 0.0, 10.0)
    comm_drop: float = _field(
        0.0, 'team network: probability that a proposal is lost', '', 0.0, 1.0, open_hi=True
    )
    comm_rate: float | None = _field(
        None,
        'team network: most proposals a dog sends per second (None: no limit; 0 in ROS)',
        'Hz',
        0.0,
        1e6,
        off=0,
        open_lo=True,
    )
    seed: int = _field(0, 'random stream of noise and drops', '', 0, 2**63 - 1, integer=True)

    #: The settings by group, each field in exactly one (docs/vocabulary.md lists them so,
    #: ``group`` reads one): the names stay flat, as YAML keys, ``--set`` and ROS parameters.
    GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        'sheep model': ('k_s', 'k_g', 'k_d', 'r_s', 'goal', 'sheep_max_speed', 'capped_model'),
        'zones': ('zones', 'pens'),
        'controller': ('controller', 'p1', 'p2', 'gamma', 'practical', 'predictive'),
        'collision rows and walls': (
            'collision',
            'collision_radius',
            'collision_bodies',
            'collision_lookahead',
            'collision_margin',
            'dog_separation',
            'walls',
            'wall_margin',
        ),
        'dog limits': ('dog_max_speed',),
        'robots': ('sheep_mode', 'robot_radius', 'offset_distance', 'arena'),
        'adaptive': (
            'adaptive',
            'adaptive_margin',
            'adaptive_zone_stds',
            'adaptive_collision_margin',
            'adaptive_window',
        ),
        'team': (
            'team_controller',
            'team_iterations',
            'team_tolerance',
            'comm_latency',
            'comm_drop',
            'comm_rate',
        ),
        'loop': ('control_rate', 'seed'),
    }

    def group(self, name: str) -> dict:
        """The values of one group of settings (``GROUPS``), by field name."""
        return {key: getattr(self, key) for key in self.GROUPS[name]}

    def __post_init__(self) -> None:
        check_settings(self)  # every field alone, from its metadata
        if self.walls == 'on' and self.arena is None:
            raise ValueError("walls 'on' needs an arena [xmin, xmax, ymin, ymax]")
        self._check_on_table()
        kind(self.controller).check(self)

    @property
    def rows_kind(self) -> 'ControllerKind':
        """The kind whose rows, nominal and settings this spec's controller runs: its own,
        or for a team kind the centralized kind the dogs split (``team_controller``)."""
        k = kind(self.controller)
        return kind(self.team_controller) if k.team is not None else k

    def _check_on_table(self) -> None:
        """With an arena, every zone's and pen's centre lies on the table: a disc off it
        is a typo (its sheep could never reach it; its rows would never bind)."""
        if self.arena is None:
            return
        xmin, xmax, ymin, ymax = self.arena
        for name in ('zones', 'pens'):
            for k, (x, y, _) in enumerate(getattr(self, name)):
                if not (xmin <= x <= xmax and ymin <= y <= ymax):
                    raise ValueError(
                        f'{name}[{k}] centre ({x:g}, {y:g}) is off the arena '
                        f'[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}]'
                    )

    @property
    def model(self) -> SheepModel:
        return SheepModel(self.k_s, self.k_g, self.k_d, self.r_s, self.goal)

    @property
    def settings(self):
        """The controller kind's own settings object (PracticalSettings, or None)."""
        return self.rows_kind.settings_from(self)

    def _switch(self, name: str) -> bool:
        """An 'on' / 'off' / 'auto' field, 'auto' resolved by the controller kind."""
        return {'on': True, 'off': False, 'auto': self.rows_kind.arena_rows_default}[
            getattr(self, name)
        ]

    @property
    def uses_bodies(self) -> bool:
        """Whether the collision rows are between robot bodies (see ``collision_bodies``)."""
        return self._switch('collision_bodies')

    @property
    def models_sheep_cap(self) -> bool:
        """Whether the rows' sheep model saturates: asked for, and a cap to saturate at."""
        return self.capped_model and self.sheep_max_speed is not None

    @property
    def drives_robots(self) -> bool:
        """Whether bodies and delays are real: a controller alone drives robots
        (dog_controller); a Scenario of point agents does not."""
        return True

    @property
    def loop_latency(self) -> float:
        """Seconds from a pose's capture to the wheels acting on its command.  A
        controller alone does not know it (0); a simulated Scenario does."""
        return 0.0

    def closing_distance(self, speed: float) -> float:
        """How far two robots closing at ``speed`` (m/s, together) come nearer between a
        pose's capture and the end of the tick its command is held: the margin each
        distance kept between bodies adds."""
        return (self.loop_latency + 1.0 / self.control_rate) * speed

    @property
    def latency_margin(self) -> float:
        """The clearance the collision rows keep beyond the collision radius (m).

        The rows hold at the poses the controller saw, but the robots keep moving for
        the loop latency and the tick the command is held, each at up to its cap: over
        that time a pair can close by (latency + 1 / rate) x (dog cap + sheep cap),
        which 'auto' keeps when the rows are between robot bodies.
        """
        if self.collision_margin != 'auto':
            return self.collision_margin
        if not (self.uses_bodies and self.drives_robots) or self.dog_max_speed is None:
            return 0.0
        speed = self.dog_max_speed + (self.sheep_max_speed or 0.0)
        return self.closing_distance(speed)

    @property
    def robot_dogs(self) -> bool:
        """Whether the dogs are robots with bodies: a controller alone drives robots
        (dog_controller); a Scenario says so with ``dog_mode``."""
        return True

    @property
    def separation_radius(self) -> float | None:
        """The distance the dog-dog rows keep between offset points, or None (no rows).

        'auto', for robot dogs of a kind that keeps dogs apart: two bodies of
        ``robot_radius`` whose offset points are ``offset_distance`` ahead of their
        centres touch only when the offset points are closer than 2 (radius + offset
        distance), whatever the headings; beyond that the rows keep what two dogs, each
        at its cap, can close over the loop's latency and one held tick.
        """
        if self.dog_separation != 'auto':
            return self.dog_separation
        if not (self.robot_dogs and kind(self.controller).keeps_dogs_apart):
            return None
        return 2.0 * (self.robot_radius + self.offset_distance) + self.closing_distance(
            2.0 * (self.dog_max_speed or 0.0)
        )

    @property
    def collision_clearance(self) -> float:
        """The distance the collision rows keep between bodies: radius plus margin."""
        return (self.collision_radius or self.r_s) + self.latency_margin

    @property
    def wall_barrier(self) -> ArenaWalls | None:
        """The wall rows this spec's controller gets, or None (see ``walls``)."""
        if not self._switch('walls') or self.arena is None:
            return None
        return ArenaWalls(self.arena, self.wall_margin)


def spec_fields() -> tuple:
    """The ControlSpec fields, with their metadata (doc, unit, range)."""
    return fields(ControlSpec)


@dataclass(frozen=True)
class ControllerKind:
    """How to build and run one kind of controller from a ControlSpec.

    ``build`` makes the HerdingController (None: a kind without a QP);
    ``geometry`` gives the barrier discs it puts in its rows; ``policy`` wraps
    the controller into the per-tick callable.
    """

    name: str
    doc: str
    policy: Callable
    build: Callable | None = None
    geometry: Callable | None = None
    settings_type: type | None = None
    needs_speed_limit: bool = False
    arena_rows_default: bool = False  # wall rows and body rows unless told otherwise
    can_adapt: bool = False
    keeps_dogs_apart: bool = True  # 'auto' dog separation for robot dogs
    team: type | None = None  # a team kind's per-dog policy (control/team.py)

    def settings_from(self, spec: ControlSpec):
        if self.settings_type is None:
            return None
        return self.settings_type.from_dict(spec.practical)

    def check(self, spec: ControlSpec) -> None:
        """Refuse a spec this kind cannot run, naming the value (before any run starts)."""
        if self.settings_type is not None:
            self.settings_from(spec)
        elif spec.practical:
            # The practical settings are validated even when another kind runs: a study
            # compares kinds under one config, and a typo must not wait for that kind.
            PracticalSettings.from_dict(spec.practical)
        PredictiveSettings.from_dict(spec.predictive)  # the same, for every kind
        if spec.adaptive and not self.can_adapt:
            adaptable = [k.name for k in KINDS.values() if k.can_adapt]
            raise ValueError(
                f'adaptive: controller {self.name!r} cannot adapt (only {", ".join(adaptable)})'
            )
        if self.needs_speed_limit and spec.dog_max_speed is None:
            raise ValueError(f'controller {self.name!r} needs dog_max_speed (a number in m/s)')
        if self.team is not None:
            kind(spec.team_controller).check(spec)


KINDS: dict[str, ControllerKind] = {
    'paper': ControllerKind(
        'paper',
        "the paper's QP as printed: min |u|^2, no limits",
        policy=lambda ctrl, spec: PaperPolicy(ctrl, spec.dog_max_speed),
        build=paper_controller,
        geometry=paper_geometry,
        keeps_dogs_apart=False,
    ),
    'practical': ControllerKind(
        'practical',
        'speed-limited: nominal pre-positioning, octagon speed rows, soft '
        'herding rows, hard collision rows (docs/practical.md)',
        policy=lambda ctrl, spec: PracticalPolicy(
            ctrl, spec.zones, spec.pens, spec.dog_max_speed, spec.settings
        ),
        build=practical_controller,
        geometry=practical_geometry,
        settings_type=PracticalSettings,
        needs_speed_limit=True,
        arena_rows_default=True,
        can_adapt=True,
    ),
    'predictive': ControllerKind(
        'predictive',
        'practical CBF-QP fed by a receding-horizon plan of the dogs, one QP per '
        'tick (docs/predictive.md)',
        policy=lambda ctrl, spec: PredictivePolicy(
            ctrl,
            spec.zones,
            spec.pens,
            spec.dog_max_speed,
            spec.control_rate,
            PredictiveSettings.from_dict(spec.predictive),
            spec.settings,
            spec.sheep_max_speed,
        ),
        build=predictive_controller,
        geometry=practical_geometry,
        settings_type=PracticalSettings,
        needs_speed_limit=True,
        arena_rows_default=True,
        can_adapt=True,
    ),
    'distributed': ControllerKind(
        'distributed',
        'one QP per dog; the dogs agree on the zone rows by ADMM over the team network '
        "(team_controller's rows, team_iterations rounds per tick; docs/team.md)",
        policy=None,
        team=DistributedPolicy,
    ),
    'allocated': ControllerKind(
        'allocated',
        'each sheep allocated to one dog, which alone keeps it out with its own QP '
        "(team_controller's rows; docs/team.md)",
        policy=None,
        team=AllocatedPolicy,
    ),
    'parked': ControllerKind(
        'parked',
        'baseline: dogs drive to the zone nearest the flock and stay (no QP)',
        policy=lambda ctrl, spec: ParkedPolicy(
            spec.zones, spec.goal, spec.dog_max_speed, spec.control_rate, spec.separation_radius
        ),
    ),
}


def kind(name: str) -> ControllerKind:
    """The registered kind ``name``; a ValueError listing the known ones otherwise."""
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f'controller must be one of {", ".join(KINDS)}, got {name!r}') from None


def _auto(value) -> float:
    """The gain a controller is built with before 'auto' is resolved from a state."""
    return 3.0 if value == 'auto' else float(value)


def build_controller(
    spec: ControlSpec, n_sheep: int, n_dogs: int, compile: str | bool = 'auto'
) -> HerdingController | None:
    """The HerdingController of ``spec.controller`` for n sheep and m dogs (None: no QP)."""
    k = spec.rows_kind
    if k.build is None:
        return None
    return k.build(
        spec.model,
        n_sheep,
        n_dogs,
        spec.zones,
        spec.pens,
        spec.dog_max_speed,
        settings=spec.settings,
        p1=_auto(spec.p1),
        p2=_auto(spec.p2),
        gamma=spec.gamma,
        collision=spec.collision,
        collision_radius=spec.collision_radius,
        dog_separation=spec.separation_radius,
        walls=spec.wall_barrier,
        capped_model=spec.models_sheep_cap,
        compile=compile,
    )


def configure(controller: HerdingController, spec: ControlSpec, sheep_xy, dog_xy) -> None:
    """Apply the spec's model, zones, collision radius and p1, p2 ('auto': chosen here).

    A controller is reused for every run of a size, so everything a run may change
    (goal, gains, zone and pen positions) is set here, before p1 and p2 are chosen;
    the run's row modifiers are given by ``make_policy`` once its policy exists.
    """
    controller.set_model(spec.model)
    controller.set_zones(*spec.rows_kind.geometry(spec.zones, spec.pens, spec.settings))
    if controller.collision_barrier is not None:
        controller.set_collision_radius(spec.collision_clearance)
    controller.sheep_max_speed = spec.sheep_max_speed
    p1, p2 = spec.p1, spec.p2
    if 'auto' in (p1, p2):
        a1, a2 = choose_p1_p2(controller, sheep_xy, dog_xy)
        p1 = a1 if p1 == 'auto' else p1
        p2 = a2 if p2 == 'auto' else p2
    controller.set_gains(p1=p1, p2=p2, gamma=spec.gamma)


def run_modifiers(spec: ControlSpec, policy) -> list[RowModifier]:
    """The run's row modifiers in order: body rows (robots), the policy's own (an
    adaptive estimate's margins, a planner's gain window), recovery last."""
    bodies = [BodyRows(spec.collision_lookahead)] if spec.uses_bodies else []
    return [*bodies, *policy.modifiers, RecoveryRows()]


def team_policy(k: ControllerKind, base, controller, spec: ControlSpec, members):
    """A team kind's policy around its base kind's: in simulation (``members`` None)
    every dog, talking over the seeded TeamNetwork; over ROS the given members, who
    hear their teammates through ``TeamPolicy.hear``."""
    policy = k.team(
        base, controller, spec.team_iterations, spec.control_rate, members, spec.team_tolerance
    )
    if members is None:
        network = TeamNetworkSettings(spec.comm_latency, spec.comm_drop, spec.comm_rate)
        policy.network = TeamNetwork(controller.n_dogs, network, spec.seed)
    return policy


def make_policy(
    spec: ControlSpec,
    sheep_xy,
    dog_xy,
    controller: HerdingController | None = None,
    team_members=None,
) -> Callable:
    """The per-tick policy of ``spec.controller`` (controller built here when not given).

    ``sheep_xy`` and ``dog_xy`` are the state at which 'auto' gains are chosen;
    ``team_members``: the dogs a team kind's policy runs here (None: all, simulated).
    """
    k, rows = kind(spec.controller), spec.rows_kind
    if rows.build is not None:
        if controller is None:
            controller = build_controller(spec, len(sheep_xy), len(dog_xy))
        configure(controller, spec, sheep_xy, dog_xy)
    policy = rows.policy(controller, spec)
    if k.team is not None:
        policy = team_policy(k, policy, controller, spec, team_members)
    if spec.adaptive:
        policy = AdaptivePolicy(
            policy,
            controller,
            spec.model,
            len(sheep_xy),
            len(dog_xy),
            spec.control_rate,
            spec.adaptive_margin,
            spec.adaptive_window,
            spec.adaptive_collision_margin,
            spec.adaptive_zone_stds,
        )
    if controller is not None:
        controller.use(run_modifiers(spec, policy))
    return policy
