"""Row modifiers: small parts that change the paper's rows A u <= b for one tick.

The HerdingController evaluates the paper's rows (and h, each row's barrier value)
and hands them to its ordered list of modifiers.  Each modifier owns its frozen
settings and the per-tick data a policy gives it (``place``, ``update``), and
writes the rows in place.  A run is configured by the list it is given
(``HerdingController.use``), not by a sequence of setter calls.

Two stages:
* ``qp_only = False``: applied on every evaluation, so ``constraints()`` and
  ``all_constraints()`` see them (body rows, the model-error margins);
* ``qp_only = True``: applied in ``solve`` only, because ``constraints()`` must
  stay the paper's rows (recovery, the collision-gain window).

The speed octagon is not a modifier of the barrier rows but of the QP's constant
rows: ``SpeedOctagon`` gives those rows and the box they sit in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from herding_ros.core.limits import cap_speed
from herding_ros.core.qp import INF

#: How far beyond a zone's edge (inside a pen's) the rows of a sheep that is on the
#: wrong side aim it [m].  The paper's rows at h < 0 only ask h to approach 0 from
#: below (the bound e^(-p t) h(0) never crosses it); aiming at this clearance
#: instead brings the sheep across the edge in finite time, after which its row is
#: the paper's again.
RECOVERY_CLEARANCE = 0.1

#: Apothem of the regular octagon inscribed in the unit circle: cos(22.5 deg).
OCTAGON_APOTHEM = float(np.cos(np.pi / 8))


@dataclass
class Tick:
    """One evaluation's rows, written in place by the modifiers.

    ``A``, ``b``, ``h`` are views of the controller's buffers; ``sheep`` (n, 2) and
    ``dogs`` (m, 2) the controlled points; ``u_nominal`` the flat nominal (solve only).
    ``min_collision`` and ``collision_gain`` are what the tick reports.
    """

    ctrl: object  # the HerdingController (not imported: it imports this module)
    A: np.ndarray
    b: np.ndarray
    h: np.ndarray
    sheep: np.ndarray
    dogs: np.ndarray
    u_nominal: np.ndarray | None = None
    min_collision: float = math.inf
    collision_gain: float = math.nan


def disc_rows(ctrl):
    """(row slice, radius, is a zone) of each zone's block of rows, then each pen's."""
    for k, disc in enumerate(ctrl.zones + ctrl.pens):
        zone = k < len(ctrl.zones)
        label = f'zone{k}' if zone else f'pen{k - len(ctrl.zones)}'
        yield ctrl.rows.slices[label], disc.radius, zone


def moved_edge(ctrl, r: float, eps, zone: bool):
    """What a row's b loses when its disc's edge moves ``eps`` towards the sheep's
    side (a zone grows to R + eps, a pen shrinks to R - eps): h = |x - c|^2 - R^2
    enters the row only through beta h (hd and hdd do not depend on R)."""
    lost = (r + eps) ** 2 - r**2 if zone else r**2 - (r - eps) ** 2
    return 0.5 * (ctrl.p1 * ctrl.p2) * lost


def pairs(ctrl, sheep_xy, dog_xy) -> np.ndarray:
    """(n, m, 2) sheep minus dog, between body centres when body rows are placed."""
    xs = np.asarray(sheep_xy, dtype=float).reshape(-1, 2)
    xd = np.asarray(dog_xy, dtype=float).reshape(-1, 2)
    body = ctrl.find(BodyRows)
    if body is not None and body.offsets is not None:
        xs, xd = xs + body.offsets[0], xd + body.offsets[1]
    return xs[:, None, :] - xd[None, :, :]


class RowModifier:
    """One change to the rows; subclasses set ``qp_only`` and write ``apply``."""

    qp_only: ClassVar[bool] = False

    def apply(self, tick: Tick) -> None:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget per-run data (a new run starts with none)."""


class BodyRows(RowModifier):
    """The collision rows between robot bodies instead of controlled points.

    ``place(sheep_offsets, dog_offsets)`` (each (k, 2): body centre minus point,
    i.e. -d (cos theta, sin theta) for a unicycle seen at its offset point, zeros for
    a point agent) is called every tick by the loop that knows the headings; until
    then, and after ``place(None, None)``, the rows are the paper's.  The rows then
    keep the *bodies* apart, count a sheep's modelled motion only where it approaches
    the dog and a robot dog's command only along its heading
    (``DogSheepCollision.body_rows``); ``lookahead`` [m] stands a robot dog's rows
    that far ahead of its centre.
    """

    def __init__(self, lookahead: float = 0.0) -> None:
        self.lookahead = float(lookahead)
        self.offsets: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        self.offsets = None

    def place(self, sheep_offsets, dog_offsets) -> None:
        if sheep_offsets is None:
            self.offsets = None
            return
        arrays = tuple(np.asarray(a, dtype=float) for a in (sheep_offsets, dog_offsets))
        for name, a in zip(('sheep_offsets', 'dog_offsets'), arrays):
            if a.ndim != 2 or a.shape[1] != 2 or not np.isfinite(a).all():
                raise ValueError(f'{name} must be finite [dx, dy] rows, got shape {a.shape}')
        self.offsets = arrays

    def apply(self, tick: Tick) -> None:
        ctrl = tick.ctrl
        if self.offsets is None or ctrl.collision_barrier is None:
            return
        sheep_offsets, dog_offsets = self.offsets
        if sheep_offsets.shape != tick.sheep.shape or dog_offsets.shape != tick.dogs.shape:
            raise ValueError(
                f'body offsets are for {len(sheep_offsets)} sheep and {len(dog_offsets)} '
                f'dogs, the rows for {len(tick.sheep)} and {len(tick.dogs)}'
            )
        reach = np.linalg.norm(dog_offsets, axis=1, keepdims=True)  # d, or 0 for a point
        headings = np.divide(-dog_offsets, reach, out=np.zeros_like(dog_offsets), where=reach > 0)
        # The paper's model sends a sheep near a dog off at metres per second; a capped
        # sheep robot closes at most at its cap, and crediting more forbids a dog's
        # escape from a sheep on either side of it (seen in the arena family).
        velocity = cap_speed(ctrl.model._velocity(tick.sheep, tick.dogs), ctrl.sheep_max_speed)
        g, b_rows, h_rows = ctrl.collision_barrier.body_rows(
            tick.sheep + sheep_offsets,
            tick.dogs + dog_offsets,
            velocity,
            ctrl.gamma,
            headings,
            self.lookahead,
            reach[:, 0],
        )
        sl = ctrl.rows.slices['collision']
        n, m = len(tick.sheep), len(tick.dogs)
        block = tick.A[sl]  # a view: written in place
        block[:] = 0.0
        rows, dogs = np.arange(n * m), 2 * np.tile(np.arange(m), n)
        block[rows, dogs] = g[:, 0]
        block[rows, dogs + 1] = g[:, 1]
        tick.b[sl], tick.h[sl] = b_rows, h_rows
        tick.min_collision = float(h_rows.min())


class VelocityErrorMargin(RowModifier):
    """Hold the collision rows against a sheep velocity off the model's (robust rows).

    ``update(covariance, residual)``: ``covariance`` (n, 2, 2) each sheep's
    velocity-error covariance at this state (an estimated model's spread);
    ``residual`` (n, 2) the model's velocity error as last observed (measured minus
    modelled), a disturbance observer for the error the spread cannot bound.  A
    row's closing speed is wrong by g . e for an error e (g the row's gradient in the
    sheep's position), so each row near contact gives up ``confidence`` standard
    deviations of g . e, per pair along the pair's own line, plus the residual's
    part closing on the dog.

    With m = min(c sigma, gamma R) + that part and eps = min(m / gamma, R), a row
    reads hd >= -gamma h + m phi(h), phi = 1 up to a clearance of eps, then falling
    to 0 over one radius R: near contact it is the radius grown by eps, and a dog
    racing to a flock from afar is not slowed by what its model does not yet know.
    For the true sheep that is hd >= -alpha(h), alpha(h) = gamma h + m (1 - phi(h)),
    class K.  The spread's cap (a radius at most doubled) keeps a prior's wide spread
    a feasible problem; the observed part is not capped.
    """

    def __init__(self, confidence: float = 2.0) -> None:
        if not (math.isfinite(confidence) and confidence >= 0):
            raise ValueError(f'confidence must be finite and >= 0, got {confidence!r}')
        self.confidence = float(confidence)
        self.error: tuple[np.ndarray, np.ndarray | None] | None = None

    def reset(self) -> None:
        self.error = None

    def update(self, covariance: np.ndarray | None, residual: np.ndarray | None = None) -> None:
        if covariance is None:
            self.error = None
            return
        cov = np.asarray(covariance, dtype=float)
        if cov.ndim != 3 or cov.shape[1:] != (2, 2) or not np.isfinite(cov).all():
            raise ValueError(f'covariance must be finite 2 x 2 matrices, got shape {cov.shape}')
        if residual is not None:
            residual = np.asarray(residual, dtype=float)
            if residual.shape != (len(cov), 2) or not np.isfinite(residual).all():
                raise ValueError(
                    f'residual must be {len(cov)} finite [vx, vy] rows, got shape {residual.shape}'
                )
        self.error = (cov, residual)

    def extra(self, ctrl, sheep_xy, dog_xy) -> np.ndarray:
        """Per collision row (sheep-major), the velocity the row gives up [m/s]:
        min(c sigma_ik, gamma R) phi_ik plus the residual's part towards the dog, with
        sigma_ik sheep i's error along its line to dog k and
        phi_ik = clip(1 - (clearance_ik - eps_ik) / R, 0, 1); zeros for no error."""
        if self.error is None or ctrl.collision_barrier is None:
            return np.zeros(ctrl.n_sheep * ctrl.n_dogs)
        return self._margin(ctrl, sheep_xy, dog_xy)[0]

    def _margin(self, ctrl, sheep_xy, dog_xy):
        cov, residual = self.error
        if len(cov) != ctrl.n_sheep:
            raise ValueError(f'covariance is for {len(cov)} sheep, the rows for {ctrl.n_sheep}')
        z = pairs(ctrl, sheep_xy, dog_xy)
        dist = np.linalg.norm(z, axis=-1)
        unit = z / np.maximum(dist, 1e-12)[..., None]
        sigma = np.sqrt(np.maximum(np.einsum('ika,iab,ikb->ik', unit, cov, unit), 0.0))
        radius = ctrl.collision_barrier.radius
        margin = np.minimum(self.confidence * sigma, ctrl.gamma * radius)
        if residual is not None:  # closing faster than modelled: -unit . r > 0
            margin = margin + np.maximum(-np.einsum('ika,ia->ik', unit, residual), 0.0)
        grown = np.minimum(margin / ctrl.gamma, radius)
        fade = np.clip(1.0 - (dist - radius - grown) / radius, 0.0, 1.0)
        return (margin * fade).reshape(-1), dist.reshape(-1)

    def apply(self, tick: Tick) -> None:
        """Subtract the error's share from the collision rows' b (rows are scaled by
        1/2: A u <= (hd + gamma h) / 2, and hd is off by |g| x the error)."""
        ctrl = tick.ctrl
        if self.error is None or ctrl.collision_barrier is None:
            return
        margin, dist = self._margin(ctrl, tick.sheep, tick.dogs)
        sl = ctrl.rows.slices['collision']
        if ctrl.collision_barrier.form == 'squared':  # |g| = 2 |z|
            tick.b[sl] -= dist * margin
        else:  # |g| = 1
            tick.b[sl] -= 0.5 * margin


class ZoneMargins(RowModifier):
    """Widen each zone (narrow each pen) by a distance of its own for each sheep.

    ``update(margins)``: (n_zones + n_pens, n), row z column i how much farther
    sheep i is kept from disc z [m] (pens after zones, each below its pen's radius);
    None for the discs as given.  A sheep's row of zone z is then the paper's row for
    the radius R_z + margin (``moved_edge``).  Per sheep, so that
    one poorly known sheep widens the zone for itself and not for the flock.
    """

    def __init__(self) -> None:
        self.margins: np.ndarray | None = None

    def reset(self) -> None:
        self.margins = None

    def update(self, margins: np.ndarray | None) -> None:
        if margins is None:
            self.margins = None
            return
        eps = np.asarray(margins, dtype=float)
        if eps.ndim != 2 or not np.isfinite(eps).all() or (eps < 0).any():
            raise ValueError(
                f'zone margins must be a (discs, sheep) array of finite values >= 0 [m], '
                f'got shape {eps.shape}'
            )
        self.margins = eps

    def apply(self, tick: Tick) -> None:
        if self.margins is None:
            return
        discs = list(disc_rows(tick.ctrl))
        if self.margins.shape != (len(discs), tick.ctrl.n_sheep):
            raise ValueError(
                f'zone margins must be {len(discs)} x {tick.ctrl.n_sheep}, '
                f'got shape {self.margins.shape}'
            )
        for k, (sl, r, zone) in enumerate(discs):
            if not zone and (self.margins[k] >= r).any():
                raise ValueError(f'a margin of a pen reaches its radius {r:g} m')
            tick.b[sl] -= moved_edge(tick.ctrl, r, self.margins[k], zone)


class RecoveryRows(RowModifier):
    """Rows of sheep on the wrong side of a disc (h < 0), in the QP only.

    With soft herding rows (``slack_penalty``) a row is aimed at RECOVERY_CLEARANCE
    beyond the edge, as a zone margin of that size would.  A hard row is left out
    (b = INF): near a zone's centre dh/dx vanishes and a min |u|^2 QP would meet it
    only with an unbounded command; its sheep is already inside, so the policy's
    nominal brings it out (control/recovery.py) while every other row keeps its
    guarantee.  Rows with h >= 0, every row of a run that never breaches, are left
    as they are.
    """

    qp_only = True

    def apply(self, tick: Tick) -> None:
        ctrl, h, b = tick.ctrl, tick.h, tick.b
        if not (h[: ctrl.n_sheep * (len(ctrl.zones) + len(ctrl.pens))] < 0).any():
            return  # the zones' and pens' blocks come first; every sheep where it belongs
        for sl, r, zone in disc_rows(ctrl):
            inside = h[sl] < 0
            if not inside.any():
                continue
            rows = b[sl]
            if ctrl.qp_settings.slack_penalty is None:  # the QP holds these rows hard
                rows[inside] = INF
            else:  # a pen's edge moves in by at most half its radius
                eps = RECOVERY_CLEARANCE if zone else min(RECOVERY_CLEARANCE, 0.5 * r)
                rows[inside] -= moved_edge(ctrl, r, eps, zone)


class CollisionGainWindow(RowModifier):
    """The collision rows' gain for this tick chosen in a window (low, high).

    ``window`` is set by the policy each tick (None: gamma).  The gain is the least
    one in [low, high] under which the nominal's approach keeps the rows (plus 10 %),
    ``high`` if it needs more (the QP then slows that approach); the other
    first-order rows (walls, the dogs' separation) keep gamma.  First-order rows read
    A u <= (hd + gain h) / 2, so a row the nominal breaks by r at gamma holds from
    gain = gamma + 2 r / h on (h > 0: the pair is clear).  The predictive policy owns
    it: its plan has checked over the horizon the approaches this admits.
    """

    qp_only = True

    def __init__(self) -> None:
        self.window: tuple[float, float] | None = None

    def reset(self) -> None:
        self.window = None

    def apply(self, tick: Tick) -> None:
        ctrl = tick.ctrl
        if self.window is None or ctrl.collision_barrier is None:
            return
        low, high = self.window
        sl = ctrl.rows.slices['collision']
        hc = tick.h[sl]
        need = low
        if tick.u_nominal is not None:
            excess = tick.A[sl] @ tick.u_nominal - tick.b[sl]
            clear = hc > 1e-9
            if clear.any():
                need = max(low, 1.1 * float(np.max(ctrl.gamma + 2.0 * excess[clear] / hc[clear])))
        tick.collision_gain = min(need, high)
        shift_collision_gain(ctrl, tick.b, tick.h, tick.collision_gain)


def shift_collision_gain(ctrl, b: np.ndarray, h: np.ndarray, gain: float):
    """Rewrite the collision rows' b from gamma to ``gain`` (b = (hd + gain h) / 2)."""
    sl = ctrl.rows.slices['collision']
    b[sl] += 0.5 * (gain - ctrl.gamma) * h[sl]


class SpeedOctagon:
    """Each dog's speed limit as the regular octagon inscribed in its circle.

    Box rows |u_x|, |u_y| <= a (a = apothem x limit) plus the four diagonal rows
    |u_x +- u_y| <= sqrt(2) a per dog: every direction keeps at least 92 % of the
    limit where a box alone keeps 71 %.  Constant rows, always hard.
    """

    def __init__(self, limit: float) -> None:
        self.limit = float(limit)

    @property
    def box(self) -> float:
        return OCTAGON_APOTHEM * self.limit

    def rows(self, n_dogs: int) -> tuple[np.ndarray, np.ndarray]:
        A = np.zeros((4 * n_dogs, 2 * n_dogs))
        for k in range(n_dogs):
            for r, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
                A[4 * k + r, 2 * k : 2 * k + 2] = (sx, sy)
        return A, np.full(4 * n_dogs, np.sqrt(2.0) * self.box)
