"""Controller kinds by name, and ``ControlSpec``: the numbers every controller is built from.

``ControlSpec`` is composed of the groups of settings in control/settings.py and the
controller group here (the kind's name is checked against the registry): one name and
one default per concept, docs/vocabulary.md generated from their metadata.  A scenario
adds its start, drive, sensing and run groups; dog_controller declares one ROS parameter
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
from herding_ros.control.settings import (
    AdaptiveSettings,
    CollisionSettings,
    DogLimits,
    LoopSettings,
    RobotSettings,
    SettingsGroup,
    SheepModelSettings,
    TeamNetworkSettings,
    TeamSettings,
    ZoneSettings,
    mapping,
)
from herding_ros.control.team import (
    ROUNDS_PER_ZONE,
    AllocatedPolicy,
    DistributedPolicy,
    TeamNetwork,
)
from herding_ros.core.barriers import ArenaWalls
from herding_ros.core.controller import HerdingController
from herding_ros.core.controller_settings import GAMMA
from herding_ros.core.design import choose_p1_p2
from herding_ros.core.row_modifiers import BodyRows, RecoveryRows, RowModifier
from herding_ros.core.validation import check_settings, setting


def _kind_name(name: str, value) -> str:
    """A registered kind's name (the registry alone knows them)."""
    return kind(value).name


@dataclass(frozen=True)
class ControllerSettings(SettingsGroup):
    """Which controller kind runs, its barrier gains and its own settings."""

    LABEL: ClassVar[str] = 'controller'

    controller: str = setting(
        'paper', 'controller kind, one of the registry (KINDS below)', parse=_kind_name
    )
    p1: Any = setting(
        'auto',
        "barrier pole p1, condition (8); 'auto': chosen from the first poses",
        '1/s',
        0.0,
        1e3,
        auto=True,
        open_lo=True,
    )
    p2: Any = setting(
        'auto',
        "barrier pole p2, condition (11); 'auto': chosen from the first poses",
        '1/s',
        0.0,
        1e3,
        auto=True,
        open_lo=True,
    )
    gamma: float = setting(GAMMA, 'collision barrier gain gamma', '1/s', 1e-6, 1e3)
    practical: dict = setting(
        None,
        'practical controller settings (PracticalSettings fields)',
        factory=dict,
        parse=mapping,
    )
    predictive: dict = setting(
        None,
        'predictive controller settings (PredictiveSettings fields)',
        factory=dict,
        parse=mapping,
    )


@dataclass(frozen=True)
class ControlSpec(
    LoopSettings,
    TeamNetworkSettings,
    TeamSettings,
    AdaptiveSettings,
    RobotSettings,
    DogLimits,
    CollisionSettings,
    ControllerSettings,
    ZoneSettings,
    SheepModelSettings,
):
    """What a dog controller needs to know, independent of ROS and of any one run.

    Its fields are its groups' (listed last to first: a dataclass takes its bases'
    fields from the last), each admitted by its own metadata; what is checked here is
    what relates them (walls need an arena, discs on the table, the kind's own rules).

    Units: metres, seconds, radians.  ``None`` means "off" (ROS parameters write 0).
    """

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

    def rounds_per_tick(self, exchanged: bool = True) -> int:
        """The distributed kind's ADMM rounds per tick: ``team_iterations``, or for 'auto'
        ROUNDS_PER_ZONE for each protected zone and pen where every round's proposals are
        exchanged (simulation), one zone's worth where a process hears its teammates once
        a tick (ROS: its rounds within a tick run on proposals a tick old, and more of
        them measured worse, docs/results/team.md)."""
        if self.team_iterations != 'auto':
            return self.team_iterations
        zones = max(1, len(self.zones) + len(self.pens)) if exchanged else 1
        return ROUNDS_PER_ZONE * zones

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
        base,
        controller,
        spec.rounds_per_tick(exchanged=members is None),
        spec.control_rate,
        members,
        spec.team_tolerance,
    )
    if members is None:
        policy.network = TeamNetwork(controller.n_dogs, spec.group('team network'), spec.seed)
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
