"""Barrier functions h and the linear rows A u <= b that autodiff derives from them.

A barrier is only a symbolic function h(x_S, x_D) >= 0 (one value per row).  The
rows on the stacked dog velocities u = [u_1x, u_1y, u_2x, ...] follow from h alone:

* h independent of the dogs (a sheep-position barrier, relative degree 2, labels
  ``vdef`` to ``hdd``):   hdd + alpha*hd + beta*h >= 0 with alpha = p1 + p2,
  beta = p1*p2.  hd = dh/dx_S f, hdd = d(hd)/dx_S f + d(hd)/dx_D u, so
  -d(hd)/dx_D u <= d(hd)/dx_S f + alpha*hd + beta*h.
* h that depends on the dogs (collision rows, relative degree 1): hd + gamma*h >= 0,
  so -dh/dx_D u <= dh/dx_S f + gamma*h.

Every row is halved, which reproduces the paper's printed rows exactly
(``herdingcon1`` and ``collisioncon1``) for the paper's h; the halving does not
change the constraint set.

The paper's ``hdd`` prints the sheep-coupling term as sum_j J^S_ji xdot_Si; the
chain rule gives sum_j (d f_i / d x_Sj) f_j, which is what ``herdingcon1``'s b^H
uses and what autodiff computes here (checked by finite differences in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from herding_ros.core.validation import check_finite, check_positive

HARD = 'hard'
SOFT = 'soft'


@dataclass(frozen=True)
class Barrier:
    """Base of every barrier: numeric parameters plus a symbolic h per row.

    ``softenable`` says whether the QP may relax the row with a slack (herding
    rows) or must keep it hard (collision rows).
    """

    softenable = True
    name = 'barrier'

    def parameters(self) -> np.ndarray:
        """The numbers that enter h symbolically (so they can change at run time)."""
        return np.zeros(0)

    def expressions(self, xs: ca.SX, xd: ca.SX, p: ca.SX) -> ca.SX:
        """h for each row as an SX column, given (n, 2) sheep, (m, 2) dogs, params p."""
        raise NotImplementedError


def _check_center(center) -> tuple[float, float]:
    c = np.asarray(center, dtype=float).ravel()
    if c.size != 2:
        raise ValueError(f'center must be [x, y], got {center!r}')
    return (check_finite('center x', c[0]), check_finite('center y', c[1]))


@dataclass(frozen=True)
class ProtectedZone(Barrier):
    """A disc the sheep must stay out of: h_i = |x_Si - x_P|^2 - R_P^2 (``herdingcon1``).

    One row per sheep; several zones compose as blocks (``allherd``).
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.3
    name = 'zone'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center', _check_center(self.center))
        object.__setattr__(self, 'radius', check_positive('zone radius', self.radius))

    def parameters(self) -> np.ndarray:
        return np.array([*self.center, self.radius])

    def expressions(self, xs, xd, p):
        d = xs - ca.repmat(p[0:2].T, xs.shape[0], 1)
        return ca.sum2(d * d) - p[2] ** 2

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which points (k, 2) lie strictly inside the disc."""
        return np.linalg.norm(np.asarray(points) - self.center, axis=-1) < self.radius


@dataclass(frozen=True)
class Pen(ProtectedZone):
    """A disc the sheep must stay in (the paper's Fig. 1b): h_i = R^2 - |x_Si - x_P|^2."""

    name = 'pen'

    def expressions(self, xs, xd, p):
        return -super().expressions(xs, xd, p)


COLLISION_FORMS = ('squared', 'distance')


def collision_barrier(dist2, radius, form: str = 'squared'):
    """h of one dog-sheep pair from its squared distance (see DogSheepCollision)."""
    return ca.sqrt(dist2) - radius if form == 'distance' else dist2 - radius**2


@dataclass(frozen=True)
class DogSheepCollision(Barrier):
    """Each dog keeps ``radius`` from each sheep: b^ik = |x_Si - x_Dk|^2 - R^2 (``allcol``).

    Rows are ordered sheep-major, as in ``allcol``: row i*m + k is sheep i, dog k.
    ``form='distance'`` uses b^ik = |x_Si - x_Dk| - R instead.  Both allow the same
    closing speed at contact, but the squared form caps it at gamma (d^2 - R^2) / 2d,
    about 2.4 m/s at 1 m for gamma = 5, so a dog running at an oncoming sheep is
    braked a metre away; the distance form allows gamma (d - R), 4.25 m/s there.
    """

    radius: float = 0.15
    form: str = 'squared'
    softenable = False
    name = 'collision'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'radius', check_positive('collision radius', self.radius))
        if self.form not in COLLISION_FORMS:
            raise ValueError(f'collision form must be one of {COLLISION_FORMS}, got {self.form!r}')

    def parameters(self) -> np.ndarray:
        return np.array([self.radius])

    def expressions(self, xs, xd, p):
        rows = []
        for i in range(xs.shape[0]):
            for k in range(xd.shape[0]):
                d = xs[i, :] - xd[k, :]
                rows.append(collision_barrier(ca.dot(d, d), p[0], self.form))
        return ca.vertcat(*rows)

    def body_rows(
        self,
        centres_s: np.ndarray,
        centres_d: np.ndarray,
        sheep_velocity: np.ndarray,
        gamma: float,
        dog_headings: np.ndarray | None = None,
        lookahead: float = 0.0,
        reach: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows between robot *bodies*, in numpy: (g (n*m, 2), b, h), row i*m+k
        reads g . u_k <= b, scaled like the compiled rows.

        Robots are seen and steered at their offset points, but they touch at their
        centres, up to two offset distances closer (a dog backing away from a sheep
        that faces a wall: points 0.20 m apart, bodies 0.08 m).  So h is taken between
        the centres, with the headings frozen over the tick (the centre moves with the
        point), and of the sheep's modelled velocity only the part that *closes* on the
        dog counts: a sheep robot pressed against a wall, still turning, or slowed by
        its speed cap does not flee as the model says, and the paper's row would let
        the dog follow it at the model's speed.  ``dog_headings`` (m, 2) unit vectors,
        rows of zeros for point dogs: a unicycle's centre moves only along its heading
        (the command's sideways part turns it), so a robot dog's row sees the
        projection of its command on the heading.  The same numbers as the compiled
        rows when nothing is shifted, turned or fleeing (tested).

        ``lookahead`` lambda > 0 (with ``reach``, each dog's offset distance d) stands
        a robot dog by the point q = centre + lambda heading, kept radius + lambda from
        the sheep: as |q - centre| = lambda, the centre keeps the radius.  q moves with
        the whole command, along the heading at full speed and sideways at lambda / d
        of it as the robot turns, so a row sees a turn towards a sheep coming and a dog
        standing sideways to a sheep keeps a command that takes it away (at the centre,
        lambda = 0, it has none until it has turned); the price is up to 2 lambda of
        extra clearance when the dog faces the sheep.
        """
        n, m = centres_s.shape[0], centres_d.shape[0]
        e = np.zeros((m, 2)) if dog_headings is None else np.asarray(dog_headings, float)
        robot = np.einsum('ij,ij->i', e, e) > 0
        lam = np.where(robot, lookahead, 0.0)
        q = centres_d + lam[:, None] * e
        z = (centres_s[:, None, :] - q[None, :, :]).reshape(-1, 2)
        dist = np.sqrt(np.einsum('ij,ij->i', z, z))
        radius = self.radius + np.tile(lam, n)  # rows are sheep-major
        if self.form == 'distance':
            h, g = dist - radius, z / np.maximum(dist, 1e-12)[:, None]
        else:
            h, g = dist**2 - radius**2, 2.0 * z
        closing = np.minimum(np.einsum('ij,ij->i', g, np.repeat(sheep_velocity, m, axis=0)), 0.0)
        if dog_headings is not None:
            gain = (
                np.zeros(m)
                if reach is None
                else np.divide(lam, reach, out=np.zeros(m), where=robot & (np.asarray(reach) > 0))
            )
            e_rows, perp = np.tile(e, (n, 1)), np.tile(np.c_[-e[:, 1], e[:, 0]], (n, 1))
            sideways = np.tile(gain, n) * np.einsum('ij,ij->i', g, perp)
            along = np.einsum('ij,ij->i', g, e_rows)[:, None] * e_rows + sideways[:, None] * perp
            g = np.where(np.tile(robot, n)[:, None], along, g)
        return 0.5 * g, 0.5 * (gamma * h + closing), h


@dataclass(frozen=True)
class DogDogSeparation(Barrier):
    """Dogs keep ``radius`` from each other (the paper's footnote): one row per pair k < l."""

    radius: float = 0.15
    softenable = False
    name = 'dog_separation'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'radius', check_positive('dog separation radius', self.radius))

    def parameters(self) -> np.ndarray:
        return np.array([self.radius])

    def expressions(self, xs, xd, p):
        m = xd.shape[0]
        rows = [
            ca.dot(xd[k, :] - xd[q, :], xd[k, :] - xd[q, :]) - p[0] ** 2
            for k in range(m)
            for q in range(k + 1, m)
        ]
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)


#: The paper group's table (about 14 ft x 7 ft): [xmin, xmax, ymin, ymax] in m.
TABLE = (-1.44, 2.43, -0.95, 1.08)


@dataclass(frozen=True)
class ArenaWalls(Barrier):
    """Every dog stays ``margin`` inside the table [xmin, xmax] x [ymin, ymax].

    Four rows per dog, h = x_D - (xmin + margin), (xmax - margin) - x_D, and the
    same in y: they depend on the dogs, so they are first-order rows
    hd + gamma h >= 0 (a dog may approach a wall no faster than gamma times its
    distance), hard like the collision rows.  ``margin`` keeps the robot's body,
    not only its offset point, off the wall (robot radius plus offset distance).
    """

    bounds: tuple[float, float, float, float] = TABLE
    margin: float = 0.15
    softenable = False
    name = 'walls'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'bounds', check_bounds('arena', self.bounds))
        margin = check_finite('wall margin', self.margin)
        xmin, xmax, ymin, ymax = self.bounds
        if margin < 0 or 2 * margin >= min(xmax - xmin, ymax - ymin):
            raise ValueError(
                f'wall margin must be >= 0 and leave room inside the arena, got {self.margin}'
            )
        object.__setattr__(self, 'margin', margin)

    def parameters(self) -> np.ndarray:
        xmin, xmax, ymin, ymax = self.bounds
        return np.array(
            [xmin + self.margin, xmax - self.margin, ymin + self.margin, ymax - self.margin]
        )

    def expressions(self, xs, xd, p):
        rows = []
        for k in range(xd.shape[0]):
            rows += [xd[k, 0] - p[0], p[1] - xd[k, 0], xd[k, 1] - p[2], p[3] - xd[k, 1]]
        return ca.vertcat(*rows)


def check_bounds(name: str, bounds) -> tuple[float, float, float, float]:
    """[xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax, finite; else ValueError."""
    arr = np.asarray(bounds, dtype=float).ravel() if bounds is not None else np.zeros(0)
    if arr.size != 4 or not np.isfinite(arr).all():
        raise ValueError(f'{name} must be [xmin, xmax, ymin, ymax], got {bounds!r}')
    if not (arr[0] < arr[1] and arr[2] < arr[3]):
        raise ValueError(f'{name} needs xmin < xmax and ymin < ymax, got {bounds!r}')
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class CustomBarrier(Barrier):
    """A user-supplied h: ``function(xs, xd) -> SX`` column, xs (n, 2) and xd (m, 2) SX.

    Example, keep every sheep left of x = 1:  ``CustomBarrier(lambda xs, xd: 1 - xs[:, 0])``.
    """

    function: Callable[[ca.SX, ca.SX], ca.SX] = field(default=None)
    hard: bool = False
    name = 'custom'

    def __post_init__(self) -> None:
        if not callable(self.function):
            raise ValueError('CustomBarrier needs a callable function(xs, xd) -> SX')

    @property
    def softenable(self) -> bool:  # type: ignore[override]
        return not self.hard

    def expressions(self, xs, xd, p):
        h = self.function(xs, xd)
        if not isinstance(h, (ca.SX, ca.MX, ca.DM)):
            h = ca.SX(h)
        return ca.vec(ca.SX(h))


@dataclass
class BarrierRows:
    """Symbolic rows for a list of barriers: A (rows x 2m), b, and h, hd, hdd(u=0)."""

    A: ca.SX
    b: ca.SX
    h: ca.SX
    hd: ca.SX
    hdd0: ca.SX
    degree: np.ndarray  # 1 or 2 per row
    soft: np.ndarray  # bool per row
    slices: dict[str, slice]  # barrier label -> row range


def derive_rows(
    barriers: list[tuple[str, Barrier, ca.SX]],
    xs: ca.SX,
    xd: ca.SX,
    f: ca.SX,
    alpha: ca.SX,
    beta: ca.SX,
    gamma: ca.SX,
) -> BarrierRows:
    """Turn barriers into halved CBF rows by automatic differentiation.

    ``barriers`` holds (label, barrier, its parameter symbols); xs, xd are (n, 2)
    and (m, 2) SX, f the (n, 2) sheep velocity expression.
    """
    xs_v, xd_v, f_v = ca.vec(xs.T), ca.vec(xd.T), ca.vec(f.T)  # [x1, y1, x2, y2, ...]
    hs, degree, soft, slices, start = [], [], [], {}, 0
    for label, barrier, p in barriers:
        h = barrier.expressions(xs, xd, p)
        rows = h.shape[0]
        slices[label] = slice(start, start + rows)
        start += rows
        for r in range(rows):
            degree.append(1 if ca.depends_on(h[r], xd_v) else 2)
        soft.extend([barrier.softenable] * rows)
        hs.append(h)
    h = ca.vertcat(*hs) if hs else ca.SX(0, 1)
    deg = np.array(degree, dtype=int)
    one, two = np.flatnonzero(deg == 1).tolist(), np.flatnonzero(deg == 2).tolist()
    h1, h2 = h[one], h[two]
    hd2 = ca.jtimes(h2, xs_v, f_v)  # derivative along sheep motion
    hdd2 = ca.jtimes(hd2, xs_v, f_v)  # hdd with the dogs at rest
    A = ca.SX(h.shape[0], xd_v.shape[0])
    b = ca.SX(h.shape[0], 1)
    hd = ca.SX(h.shape[0], 1)
    hdd0 = ca.SX(h.shape[0], 1)
    if one:
        hd1 = ca.jtimes(h1, xs_v, f_v)
        A[one, :] = -ca.jacobian(h1, xd_v)
        b[one] = hd1 + gamma * h1
        hd[one] = hd1
    if two:
        A[two, :] = -ca.jacobian(hd2, xd_v)
        b[two] = hdd2 + alpha * hd2 + beta * h2
        hd[two] = hd2
        hdd0[two] = hdd2
    return BarrierRows(
        A=0.5 * A,
        b=0.5 * b,
        h=h,
        hd=hd,
        hdd0=hdd0,
        degree=deg,
        soft=np.array(soft, dtype=bool),
        slices=slices,
    )
