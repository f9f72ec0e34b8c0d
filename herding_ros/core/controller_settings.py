"""The settings groups a HerdingController is built from (frozen: a run cannot drift)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Sequence

from herding_ros.core.barriers import ArenaWalls, Barrier, Pen, ProtectedZone
from herding_ros.core.validation import check_positive

#: The collision barrier's gain and whether its rows are on: the defaults of every
#: controller kind, the study and dog_controller (ControlSpec reads them from here).
GAMMA = 5.0
COLLISION = True


@dataclass(frozen=True)
class RowSet:
    """Which barrier rows the QP holds: one block of n rows per keep-out zone
    (``herdingcon1``), then per pen (keep-in, Fig. 1b), then custom barriers, then the
    n*m dog-sheep rows of ``allcol`` when ``collision`` is on; four wall rows per dog
    with ``walls``; dog-dog rows (the paper's footnote) when ``dog_separation`` is a
    radius.  ``capped_model``: the rows' sheep model saturates each sheep's speed at
    ``sheep_max_speed``, as sheep robots do.  ``builder``: 'graph' (one compiled
    graph), 'per_sheep' (mapped per-sheep functions, for large flocks) or 'auto'."""

    zones: Sequence[ProtectedZone] = ()
    pens: Sequence[Pen] = ()
    barriers: Sequence[Barrier] = ()
    collision: bool = COLLISION
    collision_radius: float | None = None
    collision_form: str = 'squared'
    dog_separation: float | None = None
    walls: ArenaWalls | None = None
    capped_model: bool = False
    builder: str = 'auto'


@dataclass(frozen=True)
class Gains:
    """p1, p2 of the zone rows (alpha = p1 + p2, beta = p1 p2) and the collision gain."""

    p1: float = 3.0
    p2: float = 3.0
    gamma: float = GAMMA


@dataclass(frozen=True)
class QPSettings:
    """Options of the QP beyond the paper's min |u - u_nom|^2, all off by default.

    ``velocity_box``: a box on every velocity component; ``dog_max_speed``: each dog's
    speed as the inscribed octagon (``SpeedOctagon``); ``slack_penalty``: soft herding
    rows at this price; ``relax_penalty``: when the hard rows cannot all hold, solve
    again with them soft at this much higher price and return that least-violating
    command (status 'relaxed') instead of stopping every dog.
    """

    velocity_box: float | None = None
    dog_max_speed: float | None = None
    slack_penalty: float | None = None
    relax_penalty: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                object.__setattr__(self, f.name, check_positive(f.name, value))


def grouped(settings: dict) -> tuple[RowSet, Gains, QPSettings]:
    """The three groups from flat keywords, each name to the group that has it."""
    groups = {RowSet: {}, Gains: {}, QPSettings: {}}
    for name, value in settings.items():
        group = next((g for g in groups if name in {f.name for f in fields(g)}), None)
        if group is None:
            raise TypeError(f'HerdingController has no setting {name!r}')
        groups[group][name] = value
    return tuple(g(**kw) for g, kw in groups.items())
