"""The practical controller: the paper's CBF-QP made runnable on speed-limited robots.

The paper's min |u|^2 QP waits until a barrier is nearly active and then asks a
distant dog for an unbounded velocity; with a speed cap and a 50 Hz zero-order
hold that is too late.  The practical controller keeps the paper's rows and adds:

1. **A nominal velocity that pre-positions the dogs**, so the QP
   min |u - u_nom|^2 starts from a sensible motion instead of waiting for the
   barrier to bite.  Default ``core``: every dog heads for its
   place on a small ring (``core_radius`` x the zone radius, first place facing
   the flock) inside the zone the flock would reach first at its present mean
   velocity (``core_zone``; the nearest zone when it heads for none; the
   measured comparison with always the nearest zone is in docs/results/practical.md); from
   there the dogs' 1/r^2 repulsion covers every direction of approach, and the barrier rows
   move them out towards the sheep that actually threaten.  ``guard`` (kept for
   comparison, measured worse): each dog is given a guard point between a
   threatening sheep and its zone, on the ray from the zone centre to the sheep,
   ``standoff`` short of the sheep but never inside the zone's ``guard_ring``;
   threat = margin to the boundary minus ``lookahead`` x approach speed; dogs
   are matched to the most threatening, angularly distinct sheep.
2. **Speed limits inside the QP**, rather than clipping afterwards: the regular
   octagon inscribed in |u| <= v_max (``dog_max_speed``), so a dog keeps at least
   92 % of its top speed in every direction (a box would leave 71 % on the axes).
3. **Soft herding rows, hard collision rows**: slack with a large penalty keeps
   the QP feasible when the flock cannot be held.  Dog-sheep collision rows are
   hard; only when a sheep runs at a dog faster than the dog may retreat can they
   not all hold, and then (``relax_penalty``) the command that violates them least,
   at 100 x the herding price, replaces the paper's "stop every dog" fallback,
   which left dogs standing in front of charging sheep.
4. **Collision rows on the distance, not its square** (h = |x_S - x_D| - R):
   the same closing speed at contact, but the paper's squared form brakes a
   dog running at an oncoming sheep a metre away (closing speed capped at
   gamma (d^2 - R^2) / 2d, 2.4 m/s at 1 m for gamma = 5, against 4.25 m/s;
   the study's comparison is in docs/results/practical.md).
5. **A margin against the sampling period**: the barrier uses the zone radius
   plus ``zone_margin`` (a pen minus it), the distance a sheep can travel in a
   few ticks.

It is a set of options of the same HerdingController (``dog_max_speed``,
``slack_penalty``, ``relax_penalty``, ``collision_form``, ``u_nominal``), not a
second copy of the QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herding_ros.core.barriers import Pen, ProtectedZone
from herding_ros.core.controller import HerdingController
from herding_ros.core.limits import cap_speed
from herding_ros.core.model import SheepModel
from herding_ros.core.result import ControlResult
from herding_ros.core.row_modifiers import OCTAGON_APOTHEM
from herding_ros.core.validation import check_settings, setting, settings_from_dict

SLACK_PENALTY = 1e3
#: Price of a hard (collision) row's slack when they cannot all hold: 100 x the herding rows'.
RELAX_PENALTY = 1e5


@dataclass(frozen=True)
class PracticalSettings:
    """Tuning of the practical controller (docs/practical.md; table in docs/vocabulary.md)."""

    standoff: float = setting(0.3, 'guard point this far from the guarded sheep', 'm', 0.0, 10.0)
    guard_ring: float = setting(
        0.1, 'a guard point is never closer to a keep-out boundary than this', 'm', 0.0, 10.0
    )
    reach: float | None = setting(
        None,
        'a guard point is never farther out from a keep-out boundary than this '
        '(None: no bound; 0 in ROS)',
        'm',
        1e-3,
        1e4,
        optional=True,
    )
    lookahead: float = setting(
        0.5, 'a threat is the margin this many seconds ahead', 's', 0.0, 60.0
    )
    gain: float = setting(4.0, 'nominal velocity = gain x (target - dog)', '1/s', 1e-3, 1e3)
    zone_margin: float = setting(
        0.05, 'the barrier radius inflation against sampling', 'm', 0.0, 1.0
    )
    cover_angle: float = setting(
        0.5,
        'sheep closer than this angle, seen from the zone centre, count as one clump for one dog',
        'rad',
        0.0,
        3.1416,
    )
    nominal: str = setting(
        'core',
        "'core': a ring inside the threatened zone (core_zone), or 'guard' points "
        'between threats and zones',
        choices=('core', 'guard'),
    )
    core_radius: float = setting(
        0.1, 'core ring radius as a fraction of the zone radius', '', 0.0, 1.0
    )
    core_shift: float = setting(
        0.0, 'core ring moved this fraction of the zone radius towards the flock', '', 0.0, 1.0
    )
    core_zone: str = setting(
        'first',
        "core ring in the zone the flock reaches 'first', the one on its way to its "
        "'goal', or the 'nearest'",
        choices=('first', 'goal', 'nearest'),
    )
    collision_form: str = setting(
        'distance',
        "collision barrier on the 'distance' or the paper's 'squared' distance",
        choices=('distance', 'squared'),
    )
    slack_penalty: float = setting(
        SLACK_PENALTY, "price of the herding rows' slack", '', 1e-6, 1e12
    )

    @classmethod
    def from_dict(cls, values: dict | None) -> 'PracticalSettings':
        """Settings from a config mapping (e.g. the study's ``practical:`` key)."""
        return settings_from_dict(cls, values, 'practical')

    def __post_init__(self) -> None:
        check_settings(self, 'practical')


def practical_controller(
    model: SheepModel,
    n_sheep: int,
    n_dogs: int,
    zones,
    pens,
    dog_max_speed: float | None,
    settings: PracticalSettings | None = None,
    **kwargs,
) -> HerdingController:
    """A HerdingController with the practical options: speed octagon, slack, margins."""
    if dog_max_speed is None:
        raise ValueError('the practical controller needs a dog speed limit (dog_max_speed)')
    settings = settings or PracticalSettings()
    zone_objects, pen_objects = practical_geometry(zones, pens, settings)
    return HerdingController.of(
        model,
        n_sheep,
        n_dogs,
        zones=zone_objects,
        pens=pen_objects,
        collision_form=settings.collision_form,
        dog_max_speed=dog_max_speed,
        slack_penalty=settings.slack_penalty,
        relax_penalty=RELAX_PENALTY,
        **kwargs,
    )


def practical_geometry(zones, pens, settings: PracticalSettings | None = None):
    """The barrier discs of (x, y, r) zones and pens, inflated (shrunk) by the margin."""
    margin = (settings or PracticalSettings()).zone_margin
    return (
        [ProtectedZone((x, y), r + margin) for x, y, r in zones],
        [Pen((x, y), max(r - margin, 0.5 * r)) for x, y, r in pens],
    )


def guard_points(
    sheep_xy: np.ndarray,
    sheep_vel: np.ndarray,
    zones,
    pens,
    n_dogs: int,
    settings: PracticalSettings,
) -> np.ndarray:
    """(n_dogs, 2) guard points, most threatened first (see module docstring)."""
    candidates = []  # (threat, angle, zone index, point)
    for z, (cx, cy, r) in enumerate(zones):
        rel = sheep_xy - (cx, cy)
        dist = np.maximum(np.linalg.norm(rel, axis=1), 1e-9)
        ray = rel / dist[:, None]
        approach = -np.einsum('ij,ij->i', sheep_vel, ray)  # > 0: heading in
        threat = (dist - r) - settings.lookahead * np.maximum(approach, 0.0)
        along = np.clip(
            dist - settings.standoff,
            r + settings.guard_ring,
            r + (np.inf if settings.reach is None else max(settings.reach, settings.guard_ring)),
        )
        pts = np.array([cx, cy]) + ray * along[:, None]
        for i in range(len(sheep_xy)):
            candidates.append((threat[i], np.arctan2(ray[i, 1], ray[i, 0]), z, pts[i]))
    for z, (cx, cy, r) in enumerate(pens):
        rel = sheep_xy - (cx, cy)
        dist = np.maximum(np.linalg.norm(rel, axis=1), 1e-9)
        ray = rel / dist[:, None]
        leaving = np.einsum('ij,ij->i', sheep_vel, ray)
        threat = (r - dist) - settings.lookahead * np.maximum(leaving, 0.0)
        pts = np.array([cx, cy]) + ray * (dist + settings.standoff)[:, None]
        for i in range(len(sheep_xy)):
            candidates.append((threat[i], np.arctan2(ray[i, 1], ray[i, 0]), len(zones) + z, pts[i]))
    candidates.sort(key=lambda c: c[0])
    chosen: list = []
    for c in candidates:  # distinct clumps first
        if len(chosen) == n_dogs:
            break
        if all(c[2] != q[2] or abs(_wrap(c[1] - q[1])) > settings.cover_angle for q in chosen):
            chosen.append(c)
    i = 0
    while len(chosen) < n_dogs and candidates:  # spare dogs double up on the worst threats
        chosen.append(candidates[i % len(candidates)])
        i += 1
    return np.array([c[3] for c in chosen])


def core_points(
    sheep_xy: np.ndarray,
    zones,
    n_dogs: int,
    settings: PracticalSettings,
    sheep_vel: np.ndarray | None = None,
    goal=None,
) -> np.ndarray:
    """(n_dogs, 2) points evenly on a ring inside the zone the flock threatens.

    ``core_zone='nearest'``: the zone whose boundary is nearest the flock's centre;
    ``'first'``: the zone the flock reaches first at its present mean velocity
    (``sheep_vel``), the nearest when it heads for none; ``'goal'``: the first zone on
    the straight way from the flock's centre to the sheep's ``goal``, the nearest when
    none is.  Without dogs the flock's centre runs straight at the goal (cohesion
    cancels in the mean), so 'goal' is where the flock is going, while the present
    velocity also carries a passing dog's push.  The ring is turned so
    that its first point faces the flock and moved ``core_shift`` x the zone
    radius towards it.
    """
    centres = np.array([z[:2] for z in zones], dtype=float)
    radii = np.array([z[2] for z in zones], dtype=float)
    flock = sheep_xy.mean(axis=0)
    z = int(np.argmin(np.linalg.norm(centres - flock, axis=1) - radii))
    if settings.core_zone == 'first' and sheep_vel is not None:
        z = _first_reached(flock, sheep_vel.mean(axis=0), centres, radii, z)
    if settings.core_zone == 'goal' and goal is not None:
        z = _first_reached(flock, np.asarray(goal) - flock, centres, radii, z, limit=1.0)
    towards = flock - centres[z]
    facing = np.arctan2(towards[1], towards[0])
    centre = centres[z] + settings.core_shift * radii[z] * np.array(
        [np.cos(facing), np.sin(facing)]
    )
    ring = settings.core_radius * radii[z]
    ang = facing + 2 * np.pi * np.arange(n_dogs) / n_dogs
    return centre + ring * np.c_[np.cos(ang), np.sin(ang)]


def _first_reached(
    p: np.ndarray,
    v: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    default: int,
    limit: float = np.inf,
) -> int:
    """Index of the disc a point moving at constant v from p enters first, else default
    (only discs entered by time ``limit``: 1 for the segment from p to p + v)."""
    rel = p - centres
    a = float(v @ v)
    if a < 1e-12:
        return default
    half_b = rel @ v
    disc = half_b**2 - a * (np.einsum('ij,ij->i', rel, rel) - radii**2)
    root = np.sqrt(np.maximum(disc, 0.0))
    enter, leave = (-half_b - root) / a, (-half_b + root) / a
    # Entered later, or inside already (now); a disc behind the point or off its line: never.
    t = np.where((disc >= 0) & (leave >= 0), np.maximum(enter, 0.0), np.inf)
    t = np.where(t <= limit, t, np.inf)
    # A ray that misses every disc threatens none: keep the nearest.
    return int(np.argmin(t)) if np.isfinite(t).any() else default


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def assign(dogs_xy: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Targets reordered so that dog k gets targets[result[k]]: greedy shortest pairs first."""
    m = len(dogs_xy)
    cost = np.linalg.norm(dogs_xy[:, None, :] - targets[None, :, :], axis=-1)
    out = np.full(m, -1)
    free_d, free_t = set(range(m)), set(range(len(targets)))
    for flat in np.argsort(cost, axis=None):
        k, t = divmod(int(flat), len(targets))
        if k in free_d and t in free_t:
            out[k] = t
            free_d.discard(k)
            free_t.discard(t)
            if not free_d:
                break
    return out


class PracticalPolicy:
    """Guard-point nominal + CBF-QP with box, slack and margin; see the module docstring."""

    modifiers: tuple = ()  # no row modifiers of its own: its options are the QP's

    def __init__(
        self,
        controller: HerdingController,
        zones,
        pens,
        dog_max_speed: float,
        settings: PracticalSettings | None = None,
    ) -> None:
        self.controller, self.zones, self.pens = controller, list(zones), list(pens)
        self.dog_max_speed = float(dog_max_speed)
        self.settings = settings or PracticalSettings()

    def nominal(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> np.ndarray:
        """Velocities that drive each dog to its core or guard point, within the speed cap."""
        core = self.settings.nominal == 'core' and bool(self.zones)
        # Only the 'first' core ring and guard points need the sheep's velocity.
        vel = (
            None
            if core and self.settings.core_zone != 'first'
            else self.controller.model.velocity(sheep_xy, dog_xy)
        )
        if core:
            targets = core_points(
                sheep_xy, self.zones, len(dog_xy), self.settings, vel, self.controller.model.goal
            )
        else:
            targets = guard_points(sheep_xy, vel, self.zones, self.pens, len(dog_xy), self.settings)
        order = assign(dog_xy, targets)
        u = self.settings.gain * (targets[order] - dog_xy)
        # A disc inside the QP's speed octagon, so the nominal is always admissible.
        return cap_speed(u, OCTAGON_APOTHEM * self.dog_max_speed)

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        return self.controller.solve(sheep_xy, dog_xy, u_nominal=self.nominal(sheep_xy, dog_xy))
