"""HerdingController: barrier rows (compiled once) + the ProxSuite QP + a safe fallback.

One controller object serves one problem size (n sheep, m dogs, its barriers):
the CasADi graph is built and compiled in the constructor, and every number that
may change between runs or ticks (gains, goal, p1, p2, gamma, zone centres and
radii) is a symbolic parameter, so ``set_gains`` never rebuilds anything.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from herding_ros.core.barriers import (
    ArenaWalls,
    Barrier,
    DogDogSeparation,
    DogSheepCollision,
    Pen,
    ProtectedZone,
)
from herding_ros.core.flock_rows import FlockRows, PerSheepRows
from herding_ros.core.graph_rows import GraphRows
from herding_ros.core.limits import UNBOUNDED_SPEED, cap_speed, compiled_cap
from herding_ros.core.model import COINCIDENT_DISTANCE, CoincidentAgentsError, SheepModel
from herding_ros.core.qp import INF, BarrierQP
from herding_ros.core.validation import check_points, check_positive

#: The collision barrier's gain and whether its rows are on: the defaults of every
#: controller kind, the study and dog_controller (ControlSpec reads them from here).
GAMMA = 5.0
COLLISION = True

#: Problems with n (n + m) above this use the per-sheep mapped row builder (flock_rows.py).
PER_SHEEP_ABOVE = 400

#: What ``solve`` returns when no certified command exists this tick: dogs stop.
#: Zero is finite, inside every speed limit, and what peers (Robotarium) do.
FALLBACK = 'zero velocity'


#: How far beyond a zone's edge (inside a pen's) the rows of a sheep that is on the
#: wrong side aim it [m].  The paper's rows at h < 0 only ask h to approach 0 from
#: below (the bound e^(-p t) h(0) never crosses it); aiming at this clearance
#: instead brings the sheep across the edge in finite time, after which its row is
#: the paper's again (see ``_recovery_rows``).
RECOVERY_CLEARANCE = 0.1


#: Apothem of the regular octagon inscribed in the unit circle: cos(22.5 deg).
OCTAGON_APOTHEM = float(np.cos(np.pi / 8))


def _octagon_rows(n_dogs: int, limit: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Rows |u_x + u_y|, |u_x - u_y| <= sqrt(2) a per dog (a = apothem x limit), or none.

    With the box |u_x|, |u_y| <= a they make the octagon whose corners lie on the
    circle |u| = limit: a linear stand-in for the robot's speed limit.
    """
    if limit is None:
        return np.zeros((0, 2 * n_dogs)), np.zeros(0)
    A = np.zeros((4 * n_dogs, 2 * n_dogs))
    for k in range(n_dogs):
        for r, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            A[4 * k + r, 2 * k : 2 * k + 2] = (sx, sy)
    return A, np.full(4 * n_dogs, np.sqrt(2.0) * OCTAGON_APOTHEM * limit)


@dataclass
class ControlResult:
    """One control tick: dog velocities and what the solver said about them.

    ``u`` (m, 2) is always finite.  ``ok`` is False when the QP gave no certified
    answer; then ``u`` is the fallback (zeros) and ``status`` says why.  Status
    ``'relaxed'`` (only with ``relax_penalty``): the hard rows could not all hold,
    ``u`` is the optimum with them softened and ``max_violation`` says by how much;
    ``'collision_only'``: even that failed, and ``u`` heeds only the collision and
    speed rows (see ``_relaxed``).

    It is the one per-tick result of every controller kind: a policy without a QP
    (parked, an open-loop plan) returns it with only ``u`` and ``status`` set; the
    predictive controller adds ``plan_status``.
    """

    u: np.ndarray
    status: str = 'solved'
    ok: bool = True
    solve_time: float = 0.0
    min_barrier: float = math.inf
    min_collision_barrier: float = math.inf
    max_slack: float = 0.0
    max_violation: float = 0.0
    solver_called: bool = False
    iterations: int = 0
    fallback: bool = False
    #: A planning controller's word on this tick's plan ('planned', 'plan_timeout':
    #: the budget ran out and the previous plan's next step was used, 'plan_failed').
    plan_status: str = ''
    #: The collision rows' gain this tick (gamma unless ``solve`` was given a range).
    collision_gain: float = math.nan
    extras: dict = field(default_factory=dict)


class HerdingController:
    """CBF-QP dog controller of the paper, ``dog_control`` / ``dog_control_with_col``.

    Rows (``constraints``): one block of n rows per keep-out zone (``herdingcon1``),
    then one block per pen (keep-in, Fig. 1b), then custom barriers, then the n*m
    dog-sheep rows of ``allcol`` when ``collision`` is on; four wall rows per dog
    when ``walls`` (ArenaWalls) is given; dog-dog rows (the paper's footnote) only
    when ``dog_separation`` is a radius.

    Options beyond the paper, all off by default: ``velocity_box`` (box on every
    velocity component), ``dog_max_speed`` (each dog's speed, as the regular octagon
    inscribed in that circle: box rows at 0.924 x the limit plus four diagonal rows
    per dog, so every direction keeps at least 92 % of the limit where a box keeps
    71 %), ``slack_penalty`` (soft herding rows), a nominal velocity
    passed to ``solve``, and ``relax_penalty``: when the hard rows cannot all hold
    (dogs too slow to keep clear of a fast sheep inside the box), solve once more
    with them soft at this much higher price and return that least-violating
    command with status ``'relaxed'`` instead of stopping every dog.

    ``capped_model``: the rows' sheep model saturates each sheep's speed at
    ``sheep_max_speed`` (settable without rebuilding), as sheep robots do.  With
    the paper's unbounded model a sheep far from its goal "moves" at metres per
    second and a dog "slows" it by adding its push; a capped sheep runs at its cap
    whatever the push, and only turns, so these rows credit a dog only with turning
    it.  Off by default: on the arena family the exact model's rows pull a lone dog
    out of the zone it guards after single sheep and lose more runs than the
    paper's (docs/arena.md).
    """

    def __init__(
        self,
        model: SheepModel,
        n_sheep: int,
        n_dogs: int,
        zones: Sequence[ProtectedZone] = (),
        pens: Sequence[Pen] = (),
        barriers: Sequence[Barrier] = (),
        p1: float = 3.0,
        p2: float = 3.0,
        gamma: float = GAMMA,
        collision: bool = COLLISION,
        collision_radius: float | None = None,
        collision_form: str = 'squared',
        dog_separation: float | None = None,
        velocity_box: float | None = None,
        dog_max_speed: float | None = None,
        slack_penalty: float | None = None,
        relax_penalty: float | None = None,
        walls: ArenaWalls | None = None,
        capped_model: bool = False,
        compile: str | bool = 'auto',
        rows: str = 'auto',
    ) -> None:
        if not isinstance(model, SheepModel):
            raise TypeError(f'model must be a SheepModel, got {type(model).__name__}')
        if int(n_sheep) != n_sheep or n_sheep < 1:
            raise ValueError(f'n_sheep must be a positive integer, got {n_sheep!r}')
        if int(n_dogs) != n_dogs or n_dogs < 1:
            raise ValueError(f'n_dogs must be a positive integer, got {n_dogs!r}')
        self.model, self.n_sheep, self.n_dogs = model, int(n_sheep), int(n_dogs)
        self.zones = [self._typed(z, ProtectedZone, 'zones') for z in zones]
        self.pens = [self._typed(z, Pen, 'pens') for z in pens]
        self.custom = [self._typed(z, Barrier, 'barriers') for z in barriers]
        self.walls = None if walls is None else self._typed(walls, ArenaWalls, 'walls')
        self.collision = bool(collision)
        self.use_bodies = False  # collision rows between robot bodies (set_bodies)
        self.bodies: tuple[np.ndarray, np.ndarray] | None = None
        self.capped_model = bool(capped_model)
        self._sheep_max_speed: float | None = None
        # How far ahead of a robot dog's centre its body rows stand it (see body_rows;
        # configure sets the spec's collision_lookahead).
        self.body_lookahead = 0.0
        # The model's sheep-velocity error the collision rows hold against (see
        # set_sheep_velocity_error): per-sheep 2 x 2 covariances, the confidence factor
        # and the observed residual (or None).
        self.velocity_error: tuple[np.ndarray, float, np.ndarray | None] | None = None
        # Per disc (zones, then pens) and sheep, how far that sheep's row widens the
        # zone (narrows the pen) [m] (see set_zone_margins); None: the discs as given.
        self.zone_margins: np.ndarray | None = None
        radius = model.r_s if collision_radius is None else collision_radius
        self.collision_barrier = (
            DogSheepCollision(radius, collision_form) if self.collision else None
        )
        self.separation_barrier = (
            None if dog_separation is None else DogDogSeparation(dog_separation)
        )
        self.velocity_box = (
            None if velocity_box is None else check_positive('velocity_box', velocity_box)
        )
        self.dog_max_speed = (
            None if dog_max_speed is None else check_positive('dog_max_speed', dog_max_speed)
        )
        if self.dog_max_speed is not None:
            box = OCTAGON_APOTHEM * self.dog_max_speed
            self.velocity_box = box if self.velocity_box is None else min(self.velocity_box, box)
        self.slack_penalty = (
            None if slack_penalty is None else check_positive('slack_penalty', slack_penalty)
        )
        self.relax_penalty = (
            None if relax_penalty is None else check_positive('relax_penalty', relax_penalty)
        )
        if rows not in ('auto', 'graph', 'per_sheep'):
            raise ValueError(f"rows must be 'auto', 'graph' or 'per_sheep', got {rows!r}")
        graph_only = bool(self.custom or self.walls or self.capped_model)
        if rows == 'per_sheep' and graph_only:
            raise ValueError(
                "rows='per_sheep' handles zones, pens and collision rows of the "
                'unbounded model; custom barriers, walls and a capped model '
                'need the single graph'
            )
        if rows == 'auto':
            big = self.n_sheep * (self.n_sheep + self.n_dogs) > PER_SHEEP_ABOVE
            rows = 'per_sheep' if big and not graph_only else 'graph'
        self.row_builder = rows
        self._p = np.zeros(9)
        self._build(compile)
        self.set_gains(p1=p1, p2=p2, gamma=gamma)
        self.reset()

    @staticmethod
    def _typed(item, kind, what):
        if not isinstance(item, kind):
            raise TypeError(f'{what} must hold {kind.__name__} objects, got {type(item).__name__}')
        return item

    # -- construction ------------------------------------------------------------
    def _labelled_barriers(self) -> list[tuple[str, Barrier]]:
        out = [(f'zone{i}', z) for i, z in enumerate(self.zones)]
        out += [(f'pen{i}', z) for i, z in enumerate(self.pens)]
        out += [(f'custom{i}', z) for i, z in enumerate(self.custom)]
        if self.collision_barrier is not None:
            out.append(('collision', self.collision_barrier))
        if self.walls is not None:
            out.append(('walls', self.walls))
        if self.separation_barrier is not None:
            out.append(('dog_separation', self.separation_barrier))
        return out

    def _build(self, compile_mode) -> None:
        n, m = self.n_sheep, self.n_dogs
        labelled = self._labelled_barriers()
        params = [b.parameters() for _, b in labelled]
        # The capped model's speed is the last parameter, after every barrier's.
        self._p = np.r_[np.zeros(9), *params, [UNBOUNDED_SPEED] if self.capped_model else []]
        self._p[:6] = self.model.gain_vector()
        offsets = np.cumsum([9] + [q.size for q in params])
        self._param_slices = {
            label: slice(int(a), int(b_))
            for (label, _), a, b_ in zip(labelled, offsets[:-1], offsets[1:])
        }
        # The position and parameter buffers are the compiled functions' inputs (bound below):
        # one validated copy of the positions per tick, none of the parameters.
        self._xs = np.zeros(2 * n)
        self._xd = np.zeros(2 * m)
        self._min_soft = self._min_collision = math.inf  # of the last evaluated rows
        if self.row_builder == 'per_sheep':
            form = self.collision_barrier.form if self.collision else 'squared'
            self._builder = FlockRows(
                PerSheepRows(
                    n,
                    m,
                    len(self.zones),
                    len(self.pens),
                    self.collision,
                    self.separation_barrier is not None,
                    compile_mode,
                    collision_form=form,
                ),
                self._xs,
                self._xd,
                self._p,
                self._layout_params,
            )
        else:
            self._builder = GraphRows(
                self.model,
                labelled,
                self._param_slices,
                self._xs,
                self._xd,
                self._p,
                compile_mode,
                capped=self.capped_model,
            )
        self.rows, self.n_rows = self._builder.rows, self._builder.n_rows
        self.compiled = self._builder.compiled
        beyond = [
            self.rows.slices[k].start for k in ('walls', 'dog_separation') if k in self.rows.slices
        ]
        self.n_paper_rows = min(beyond, default=self.n_rows)  # rows the paper prints
        self.soft = self.rows.soft
        self.collision_rows = np.zeros(self.n_rows, dtype=bool)
        if 'collision' in self.rows.slices:
            self.collision_rows[self.rows.slices['collision']] = True
        self._speed_A, self._speed_b = _octagon_rows(m, self.dog_max_speed)
        k = len(self._speed_b)
        # The QP sees the barrier rows, then the constant speed rows (always hard).
        self._A_qp = np.zeros((self.n_rows + k, 2 * m))
        self._b_qp = np.zeros(self.n_rows + k)
        self._A_qp[self.n_rows :], self._b_qp[self.n_rows :] = self._speed_A, self._speed_b
        soft = np.r_[self.soft, np.zeros(k, dtype=bool)]
        self._qp = BarrierQP(2 * m, soft, self.slack_penalty, self.velocity_box)
        self._relaxed_qp = None
        if self.relax_penalty is not None:
            prices = np.where(
                self.soft, self.slack_penalty or self.relax_penalty, self.relax_penalty
            )
            relax = np.r_[np.ones(self.n_rows, dtype=bool), np.zeros(k, dtype=bool)]
            self._relaxed_qp = BarrierQP(
                2 * m, relax, np.r_[prices, np.zeros(k)], self.velocity_box
            )

    # -- parameters --------------------------------------------------------------
    def set_gains(
        self, p1: float | None = None, p2: float | None = None, gamma: float | None = None
    ) -> None:
        """Change p1, p2 (alpha = p1 + p2, beta = p1 * p2) or gamma without rebuilding."""
        self.p1 = check_positive('p1', p1) if p1 is not None else self.p1
        self.p2 = check_positive('p2', p2) if p2 is not None else self.p2
        self.gamma = check_positive('gamma', gamma) if gamma is not None else self.gamma
        self._p[6:9] = (self.p1 + self.p2, self.p1 * self.p2, self.gamma)

    def set_model(self, model: SheepModel) -> None:
        """Change the sheep gains or goal (same problem size) without rebuilding."""
        if not isinstance(model, SheepModel):
            raise TypeError(f'model must be a SheepModel, got {type(model).__name__}')
        self.model = model
        self._p[:6] = model.gain_vector()

    def set_zones(
        self, zones: Sequence[ProtectedZone] | None = None, pens: Sequence[Pen] | None = None
    ) -> None:
        """Move or resize the keep-out zones and pens (same counts) without rebuilding.

        Their centres and radii are parameters of the compiled rows, so one
        controller serves every run of a Monte Carlo cell whatever its geometry.
        """
        for label, new, old in (('zones', zones, self.zones), ('pens', pens, self.pens)):
            if new is None:
                continue
            kind = ProtectedZone if label == 'zones' else Pen
            new = [self._typed(z, kind, label) for z in new]
            if len(new) != len(old):
                raise ValueError(
                    f'this controller was built for {len(old)} {label}, got {len(new)}'
                )
            old[:] = new
            prefix = 'zone' if label == 'zones' else 'pen'
            for i, z in enumerate(new):
                self._p[self._param_slices[f'{prefix}{i}']] = z.parameters()

    @property
    def sheep_max_speed(self) -> float | None:
        """A sheep robot's top speed (None: unbounded, the paper's sheep).

        The body rows credit a sheep's modelled closing motion at most at this speed,
        and a ``capped_model`` saturates the rows' sheep model at it.
        """
        return self._sheep_max_speed

    @sheep_max_speed.setter
    def sheep_max_speed(self, value: float | None) -> None:
        self._sheep_max_speed = None if value is None else check_positive('sheep_max_speed', value)
        if self.capped_model:
            self._p[-1] = compiled_cap(self._sheep_max_speed)

    def set_collision_radius(self, radius: float) -> None:
        """Change the dog-sheep collision radius (collision rows on) without rebuilding."""
        if self.collision_barrier is None:
            raise ValueError('this controller has no collision rows')
        self.collision_barrier = DogSheepCollision(
            check_positive('collision radius', radius), self.collision_barrier.form
        )
        self._p[self._param_slices['collision']] = self.collision_barrier.parameters()

    def set_sheep_velocity_error(
        self,
        covariance: np.ndarray | None,
        confidence: float = 2.0,
        residual: np.ndarray | None = None,
    ) -> None:
        """Hold the collision rows against a sheep velocity off the model's (robust rows).

        ``covariance`` (n, 2, 2): each sheep's velocity-error covariance at this state
        (an estimated model's spread), None for an exact model.  A row's closing speed
        is wrong by g . e for an error e (g the row's gradient in the sheep's position),
        so each row near contact gives up ``confidence`` standard deviations of g . e:
        per pair, along the pair's own line, not the flock's worst sheep on every axis.
        ``residual`` (n, 2): the model's velocity error as last observed (measured
        velocity minus the model's), a disturbance observer for the error the spread
        cannot bound (before any data a sheep near a dog may flee metres per second
        slower than the prior says): its part closing on the dog is given up too.

        With m = min(c sigma, gamma R) + that part and eps = min(m / gamma, R), a row
        reads hd >= -gamma h + m phi(h), phi = 1 up to a clearance of eps, then falling
        to 0 over one radius R: near contact it is the radius grown by eps (the set
        h >= eps is kept, as a grown radius keeps it), and a dog racing to a flock from
        afar is not slowed by what its model does not yet know.  For the true sheep
        that is hd >= -alpha(h), alpha(h) = gamma h + m (1 - phi(h)), class K.  The
        spread's cap (a radius at most doubled) leaves a prior's wide spread a feasible
        problem; the observed part is not capped.
        """
        if covariance is None:
            self.velocity_error = None
            return
        cov = np.asarray(covariance, dtype=float)
        if cov.shape != (self.n_sheep, 2, 2) or not np.isfinite(cov).all():
            raise ValueError(
                f'covariance must be {self.n_sheep} finite 2 x 2 matrices, got shape {cov.shape}'
            )
        if not (math.isfinite(confidence) and confidence >= 0):
            raise ValueError(f'confidence must be finite and >= 0, got {confidence!r}')
        if residual is not None:
            residual = np.asarray(residual, dtype=float)
            if residual.shape != (self.n_sheep, 2) or not np.isfinite(residual).all():
                raise ValueError(
                    f'residual must be {self.n_sheep} finite [vx, vy] rows, '
                    f'got shape {residual.shape}'
                )
        self.velocity_error = (cov, float(confidence), residual)

    def set_zone_margins(self, margins: np.ndarray | None) -> None:
        """Widen each zone (narrow each pen) by a distance of its own for each sheep.

        ``margins`` (n_zones + n_pens, n): row z, column i is how much farther sheep i
        is kept from zone z's disc [m] (pens follow the zones, each margin below its
        pen's radius); None for the discs as given.  A sheep's row of zone z is then
        the paper's row for the radius R_z + margin: h = |x_i - c|^2 - R^2 enters the
        row only through beta h (hd and hdd do not depend on R), so the row's b drops
        by beta ((R + e)^2 - R^2) / 2.  Per sheep, so that one poorly known sheep
        widens the zone for itself and not for the flock.
        """
        if margins is None:
            self.zone_margins = None
            return
        discs = self.zones + self.pens
        eps = np.asarray(margins, dtype=float)
        if eps.shape != (len(discs), self.n_sheep) or not np.isfinite(eps).all() or (eps < 0).any():
            raise ValueError(
                f'zone margins must be {len(discs)} x {self.n_sheep} finite '
                f'values >= 0 [m], got shape {eps.shape}'
            )
        for k, pen in enumerate(self.pens):
            if (eps[len(self.zones) + k] >= pen.radius).any():
                raise ValueError(f'a margin of pen {k} reaches its radius {pen.radius:g} m')
        self.zone_margins = eps

    def _disc_rows(self):
        """(row slice, radius, is a zone) of each zone's block of rows, then each pen's."""
        for k, disc in enumerate(self.zones + self.pens):
            zone = k < len(self.zones)
            label = f'zone{k}' if zone else f'pen{k - len(self.zones)}'
            yield self.rows.slices[label], disc.radius, zone

    def _moved_edge(self, r: float, eps, zone: bool):
        """What a row's b loses when its disc's edge moves ``eps`` towards the sheep's side
        (a zone grows to R + eps, a pen shrinks to R - eps): h = |x - c|^2 - R^2 enters the
        row only through beta h (hd and hdd do not depend on R)."""
        lost = (r + eps) ** 2 - r**2 if zone else r**2 - (r - eps) ** 2
        return 0.5 * (self.p1 * self.p2) * lost

    def _tighten_zones(self, b: np.ndarray) -> None:
        """Subtract each sheep's zone margin from its zone and pen rows' b."""
        for k, (sl, r, zone) in enumerate(self._disc_rows()):
            b[sl] -= self._moved_edge(r, self.zone_margins[k], zone)

    def _pairs(self, sheep_xy, dog_xy) -> np.ndarray:
        """(n, m, 2) sheep minus dog, between body centres when the rows use bodies."""
        xs = np.asarray(sheep_xy, dtype=float).reshape(-1, 2)
        xd = np.asarray(dog_xy, dtype=float).reshape(-1, 2)
        if self.bodies is not None:
            xs, xd = xs + self.bodies[0], xd + self.bodies[1]
        return xs[:, None, :] - xd[None, :, :]

    def collision_extra(self, sheep_xy, dog_xy) -> np.ndarray:
        """Per collision row (sheep-major), the velocity the row gives up for the model's
        error [m/s]: min(c sigma_ik, gamma R) phi_ik plus the observed residual's part
        towards the dog, with sigma_ik sheep i's error along its line to dog k and
        phi_ik = clip(1 - (clearance_ik - eps_ik) / R, 0, 1); zeros for an exact model."""
        if self.velocity_error is None or self.collision_barrier is None:
            return np.zeros(self.n_sheep * self.n_dogs)
        return self._collision_margin(sheep_xy, dog_xy)[0]

    def _collision_margin(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray]:
        """(collision_extra's margins, the pair distances they were faded by), per row."""
        cov, confidence, residual = self.velocity_error
        z = self._pairs(sheep_xy, dog_xy)
        dist = np.linalg.norm(z, axis=-1)
        unit = z / np.maximum(dist, 1e-12)[..., None]
        sigma = np.sqrt(np.maximum(np.einsum('ika,iab,ikb->ik', unit, cov, unit), 0.0))
        radius = self.collision_barrier.radius
        margin = np.minimum(confidence * sigma, self.gamma * radius)
        if residual is not None:  # closing faster than modelled: -unit . r > 0
            margin = margin + np.maximum(-np.einsum('ika,ia->ik', unit, residual), 0.0)
        grown = np.minimum(margin / self.gamma, radius)
        fade = np.clip(1.0 - (dist - radius - grown) / radius, 0.0, 1.0)
        return (margin * fade).reshape(-1), dist.reshape(-1)

    def _tighten_collision(self, b: np.ndarray, xs: np.ndarray, xd: np.ndarray) -> None:
        """Subtract the velocity error's share from the collision rows' b (rows are
        scaled by 1/2: A u <= (hd + gamma h) / 2, and hd is off by |g| x the error)."""
        margin, dist = self._collision_margin(xs, xd)
        sl = self.rows.slices['collision']
        if self.collision_barrier.form == 'squared':  # |g| = 2 |z|
            b[sl] -= dist * margin
        else:  # |g| = 1
            b[sl] -= 0.5 * margin

    def reset(self) -> None:
        """Forget warm-start state, e.g. between Monte Carlo runs."""
        self._qp.reset()
        if self._relaxed_qp is not None:
            self._relaxed_qp.reset()

    # -- evaluation --------------------------------------------------------------
    def _positions(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray]:
        """Validated flat copies [x1, y1, x2, ...] of the positions (fast path for arrays)."""
        for out, value, name, count in (
            (self._xs, sheep_xy, 'sheep_xy', self.n_sheep),
            (self._xd, dog_xy, 'dog_xy', self.n_dogs),
        ):
            if (
                type(value) is np.ndarray
                and value.dtype == np.float64
                and value.shape == (count, 2)
            ):
                out[:] = value.reshape(-1)
                if not math.isfinite(out @ out):
                    check_points(name, value, count)  # raises, naming the bad row
            else:
                out[:] = check_points(name, value, count).reshape(-1)
        return self._xs, self._xd

    def _evaluate(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows for one state; the arrays returned are overwritten by the next call."""
        xs, xd = self._positions(sheep_xy, dog_xy)
        A, b, h, finite, self._min_soft, self._min_collision = self._builder.evaluate()
        if not finite:
            self._raise_coincident(xs.reshape(-1, 2), xd.reshape(-1, 2))
        if self.bodies is not None:
            self._body_rows(A, b, h, xs.reshape(-1, 2), xd.reshape(-1, 2))
        if self.velocity_error is not None and self.collision_barrier is not None:
            self._tighten_collision(b, xs.reshape(-1, 2), xd.reshape(-1, 2))
        if self.zone_margins is not None:
            self._tighten_zones(b)
        return A, b, h

    def _recovery_rows(self, b: np.ndarray, h: np.ndarray) -> None:
        """Rows of sheep on the wrong side of a disc (h < 0).

        With soft herding rows (``slack_penalty``) a row is aimed at RECOVERY_CLEARANCE
        beyond the edge: b drops by beta ((R + c)^2 - R^2) / 2 as for a zone margin.  A hard row is left out
        (b = INF): near a zone's centre dh/dx vanishes and a min |u|^2 QP would meet
        it only with an unbounded command; its sheep is already inside, so the
        policy's nominal brings it out (control/recovery.py) while every other row
        keeps its guarantee.  Rows with h >= 0, i.e. every row of a run that never
        breaches, are untouched.
        """
        if not (h[: self.n_sheep * (len(self.zones) + len(self.pens))] < 0).any():
            return  # the zones' and pens' blocks come first; every sheep where it belongs
        for sl, r, zone in self._disc_rows():
            inside = h[sl] < 0
            if not inside.any():
                continue
            rows = b[sl]
            if self.slack_penalty is None:  # the QP holds these rows hard
                rows[inside] = INF
            else:  # a pen's edge moves in by at most half its radius
                eps = RECOVERY_CLEARANCE if zone else min(RECOVERY_CLEARANCE, 0.5 * r)
                rows[inside] -= self._moved_edge(r, eps, zone)

    def set_bodies(self, sheep_offsets, dog_offsets) -> None:
        """Where each robot's body centre is, from its controlled point (used when
        ``use_bodies``; ignored otherwise, so every loop may call it every tick).

        ``sheep_offsets`` (n, 2) and ``dog_offsets`` (m, 2): centre minus point, i.e.
        -d (cos theta, sin theta) for a unicycle seen at its offset point, zeros for a
        point agent.  The collision rows then keep the *bodies* apart, count a
        sheep's modelled motion only where it approaches the dog and a robot dog's
        command only along its heading (``DogSheepCollision.body_rows``); None goes
        back to the paper's rows.
        """
        if not self.use_bodies or self.collision_barrier is None:
            return
        if sheep_offsets is None:
            self.bodies = None
            return
        shapes = ((self.n_sheep, 2), (self.n_dogs, 2))
        arrays = tuple(np.asarray(a, dtype=float) for a in (sheep_offsets, dog_offsets))
        for name, a, shape in zip(('sheep_offsets', 'dog_offsets'), arrays, shapes):
            if a.shape != shape or not np.isfinite(a).all():
                raise ValueError(
                    f'{name} must be {shape[0]} finite [dx, dy] rows, got shape {a.shape}'
                )
        self.bodies = arrays

    def _body_rows(self, A, b, h, xs: np.ndarray, xd: np.ndarray) -> None:
        """Overwrite the collision rows with the body rows (same layout, sheep-major)."""
        sl = self.rows.slices['collision']
        n, m = self.n_sheep, self.n_dogs
        sheep_offsets, dog_offsets = self.bodies
        reach = np.linalg.norm(dog_offsets, axis=1, keepdims=True)  # d, or 0 for a point
        headings = np.divide(-dog_offsets, reach, out=np.zeros_like(dog_offsets), where=reach > 0)
        # The paper's model sends a sheep near a dog off at metres per second; a capped
        # sheep robot closes at most at its cap, and crediting more forbids a dog's
        # escape from a sheep on either side of it (seen in the arena family).
        velocity = cap_speed(self.model._velocity(xs, xd), self.sheep_max_speed)
        g, b_rows, h_rows = self.collision_barrier.body_rows(
            xs + sheep_offsets,
            xd + dog_offsets,
            velocity,
            self.gamma,
            headings,
            self.body_lookahead,
            reach[:, 0],
        )
        block = A[sl]  # a view: written in place
        block[:] = 0.0
        rows, dogs = np.arange(n * m), 2 * np.tile(np.arange(m), n)
        block[rows, dogs] = g[:, 0]
        block[rows, dogs + 1] = g[:, 1]
        b[sl], h[sl] = b_rows, h_rows
        self._min_collision = float(h_rows.min())

    def _layout_params(self) -> dict:
        p, sl = self._p, self._param_slices
        zones = [p[sl[f'zone{i}']] for i in range(len(self.zones))]
        pens = [p[sl[f'pen{i}']] for i in range(len(self.pens))]
        return {
            'zones': np.concatenate(zones) if zones else np.zeros(0),
            'pens': np.concatenate(pens) if pens else np.zeros(0),
            'collision': p[sl['collision']][0] if 'collision' in sl else 0.0,
            'dog_separation': p[sl['dog_separation']][0] if 'dog_separation' in sl else 0.0,
        }

    def _raise_coincident(self, xs: np.ndarray, xd: np.ndarray) -> None:
        self.model.velocity(xs, xd)  # raises CoincidentAgentsError naming the pair
        if self.separation_barrier is not None:
            dd = np.linalg.norm(xd[:, None] - xd[None], axis=-1) + np.eye(len(xd))
            if dd.min() < COINCIDENT_DISTANCE:
                raise CoincidentAgentsError('two dogs coincide')
        raise CoincidentAgentsError('barrier rows are not finite at this state')

    def constraints(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray]:
        """The paper's rows A u <= b (zone blocks, then ``allcol``), as fresh arrays."""
        A, b, _ = self._evaluate(sheep_xy, dog_xy)
        k = self.n_paper_rows
        return A[:k].copy(), b[:k].copy()

    def _admit_approach(self, A, b, h, u_nom, low: float, high: float) -> float:
        """Set the collision rows of (A, b) to the gain ``u_nom`` needs in [low, high].

        First-order rows read A u <= (hd + gain h) / 2, so a row u_nom breaks by r at
        gamma holds from gain = gamma + 2 r / h on (h > 0: the pair is clear).
        """
        sl = self.rows.slices['collision']
        hc = h[sl]
        need = low
        if u_nom is not None:
            excess = A[sl] @ u_nom - b[sl]
            clear = hc > 1e-9
            if clear.any():
                need = max(low, 1.1 * float(np.max(self.gamma + 2.0 * excess[clear] / hc[clear])))
        gain = min(need, high)
        self._with_collision_gain(b, h, gain)
        return gain

    def _with_collision_gain(self, b, h, gain: float) -> None:
        sl = self.rows.slices['collision']
        b[sl] += 0.5 * (gain - self.gamma) * h[sl]

    def all_constraints(
        self, sheep_xy, dog_xy, collision_gain: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every row the QP sees, dog-dog rows included (no box or slack), the
        collision rows at ``collision_gain`` if given (a ``ControlResult``'s)."""
        A, b, h = self._evaluate(sheep_xy, dog_xy)
        b = b.copy()
        if collision_gain is not None and self.collision_barrier is not None:
            self._with_collision_gain(b, h, collision_gain)
        return A.copy(), b

    def barrier_values(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """h, hd and hdd (dogs at rest) for every row, e.g. for the p1/p2 conditions."""
        self._positions(sheep_xy, dog_xy)
        return tuple(out.copy() for out in self._builder.values())  # reads the buffers

    def _relaxed(self, A, b, u_nom, failed):
        """The ``relax_penalty`` fallbacks, in order; (outcome, status).

        1. every row soft (hard rows at relax_penalty): status 'relaxed';
        2. if that fails too, the herding rows left out, collision and speed rows
           kept (soft at relax_penalty): status 'collision_only'.  Dogs far behind
           a lost flock make the herding slacks enormous and the QP ill-posed;
           without this stage they would stand still for the rest of the run.
        """
        relaxed = self._relaxed_qp.solve(A, b, u_nom)
        if relaxed.status == 'solved':
            return relaxed, 'relaxed'
        b_clear = b.copy()
        b_clear[: self.n_rows][self.soft] = INF
        clear = self._relaxed_qp.solve(A, b_clear, u_nom)
        if clear.status == 'solved':
            return clear, 'collision_only'
        return failed, failed.status

    def solve(
        self, sheep_xy, dog_xy, u_nominal=None, collision_gains: tuple[float, float] | None = None
    ) -> ControlResult:
        """One control tick: rows, QP, fallback.  Never returns a non-finite ``u``.

        ``collision_gains`` (low, high): the collision rows' gain for this tick is the
        least one in [low, high] under which ``u_nominal``'s approach keeps them (plus
        10 %), ``high`` if it needs more (the QP then slows that approach); the other
        first-order rows (walls, the dogs' separation) keep gamma.  The predictive
        controller passes it: its plan has checked over the horizon the approaches this
        admits.  ``ControlResult.collision_gain`` reports the gain used.
        """
        t0 = time.perf_counter()
        A, b, h = self._evaluate(sheep_xy, dog_xy)
        self._recovery_rows(b, h)  # the QP's rows only: constraints() stays the paper's
        u_nom = None
        if u_nominal is not None:
            u_nom = np.asarray(u_nominal, dtype=float).reshape(-1)
            if u_nom.size != 2 * self.n_dogs or not np.isfinite(u_nom).all():
                raise ValueError(f'u_nominal must be {self.n_dogs} finite [vx, vy] rows')
        gain = self.gamma
        if collision_gains is not None and self.collision_barrier is not None:
            gain = self._admit_approach(A, b, h, u_nom, *collision_gains)
        if len(self._speed_b):
            self._A_qp[: self.n_rows], self._b_qp[: self.n_rows] = A, b
            A, b = self._A_qp, self._b_qp
        out = self._qp.solve(A, b, u_nom)
        status = out.status
        if status != 'solved' and self._relaxed_qp is not None:
            out, status = self._relaxed(A, b, u_nom, out)
        ok = status in ('solved', 'relaxed', 'collision_only')
        u = out.u if ok else np.zeros(2 * self.n_dogs)
        checked = out.solver_called or status in ('relaxed', 'collision_only')
        max_violation = self._qp.max_violation(A, b, u) if checked else 0.0
        return ControlResult(
            u=u.reshape(self.n_dogs, 2),
            status=status,
            ok=ok,
            solve_time=time.perf_counter() - t0,
            min_barrier=self._min_soft,
            min_collision_barrier=self._min_collision,
            max_slack=float(out.slack.max()) if ok and out.slack.size else 0.0,
            max_violation=max_violation,
            solver_called=out.solver_called,
            iterations=out.iterations,
            fallback=not ok,
            collision_gain=gain,
        )
