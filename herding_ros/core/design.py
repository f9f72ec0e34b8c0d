"""Design parameters p1, p2: the paper's conditions ``eq:condition_on_p1`` and ``_p2``.

    p1 > 0 and p1 > -hd(x0) / h(x0)
    p2 > 0 and p2 > -(hdd(x0) + p1 hd(x0)) / (hd(x0) + p1 h(x0))

They make v = hd + p1 h and h start non-negative, which the second-order barrier
needs.  hdd is evaluated with the dogs at rest (the paper leaves u_D(0) open; at
rest is what a controller that has not yet moved sees).  Checked over every
herding row (each sheep, each zone or pen) whose sheep is on the right side:
a row with h < 0 (a sheep already inside a zone or outside a pen) admits no p1,
and the controller aims it back across the edge instead (``RECOVERY_CLEARANCE``
in core/controller.py); the bounds come from the other rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DesignReport:
    """Lower bounds on p1 and p2 at a state, and which conditions a choice violates."""

    p1_lower: float
    p2_lower: float
    violations: list[str] = field(default_factory=list)
    #: Herding rows that start at h <= 0: their sheep are driven out first.
    recovering: list[int] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.violations


def _herding_values(controller, sheep_xy, dog_xy):
    """h, hd, hdd of every herding row (relative degree 2)."""
    h, hd, hdd = controller.barrier_values(sheep_xy, dog_xy)
    two = controller.rows.degree == 2
    return h[two], hd[two], hdd[two]


def _right_side(h, hd, hdd):
    """The rows the conditions bind: those whose sheep is on the right side (h > 0)."""
    ok = h > 0
    return h[ok], hd[ok], hdd[ok]


def p2_lower_bound(h: np.ndarray, hd: np.ndarray, hdd: np.ndarray, p1: float) -> float:
    """Smallest admissible p2 (exclusive) for a given p1: max(0, -(hdd + p1 hd)/(hd + p1 h))."""
    v = hd + p1 * h
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(v > 0, -(hdd + p1 * hd) / v, np.inf)
    return float(max(0.0, ratio.max(initial=0.0)))


def check_design(
    controller, sheep_xy, dog_xy, p1: float | None = None, p2: float | None = None
) -> DesignReport:
    """Check p1, p2 (default: the controller's) against both conditions at a state."""
    p1 = controller.p1 if p1 is None else p1
    p2 = controller.p2 if p2 is None else p2
    h, hd, hdd = _herding_values(controller, sheep_xy, dog_xy)
    violations = []
    recovering = np.flatnonzero(h <= 0).tolist()
    with np.errstate(divide='ignore', invalid='ignore'):
        p1_lower = float(max(0.0, np.where(h > 0, -hd / h, 0.0).max(initial=0.0)))
    if p1 <= 0 or p1 <= p1_lower:
        violations.append(f'p1 = {p1:g} violates eq:condition_on_p1: need p1 > {p1_lower:.4g}')
    p2_lower = p2_lower_bound(*_right_side(h, hd, hdd), p1)
    if p2 <= 0 or p2 <= p2_lower:
        violations.append(
            f'p2 = {p2:g} violates eq:condition_on_p2 for p1 = {p1:g}: need p2 > {p2_lower:.4g}'
        )
    return DesignReport(p1_lower, p2_lower, violations, recovering)


def wrong_side(zones, pens, sheep_xy) -> list[tuple[int, int, float]]:
    """(sheep index, disc index, depth [m]) for every sheep on the wrong side of a disc
    (x, y, r): inside a zone, or outside a pen; discs are numbered zones first, then pens."""
    xs = np.asarray(sheep_xy, dtype=float).reshape(-1, 2)
    out = []
    for k, (x, y, r) in enumerate([*zones, *pens]):
        sign = 1.0 if k < len(zones) else -1.0
        depth = sign * (r - np.hypot(xs[:, 0] - x, xs[:, 1] - y))
        out += [(int(i), k, float(depth[i])) for i in np.flatnonzero(depth > 0)]
    return out


def intrusions(zones, pens, sheep_xy) -> list[tuple[int, str, float]]:
    """(sheep index, 'zone k' or 'pen k', depth [m]) for every sheep on the wrong side
    of a disc given as (x, y, r): the words an operator needs when dogs must expel."""
    n = len(zones)
    return [
        (i, f'zone {k}' if k < n else f'pen {k - n}', depth)
        for i, k, depth in wrong_side(zones, pens, sheep_xy)
    ]


def choose_p1_p2(
    controller,
    sheep_xy,
    dog_xy,
    margin: float = 1.2,
    floor: float = 1.0,
    ceiling: float | None = None,
) -> tuple[float, float]:
    """Pick p1, p2 that satisfy both conditions with a safety ``margin`` at this state.

    p1 = max(floor, margin * bound1); p2 likewise for that p1, both over the rows
    whose sheep are on the right side.  Raises ValueError when a bound exceeds
    ``ceiling``.
    """
    if margin <= 1.0:
        raise ValueError(f'margin must be > 1 so that the conditions hold strictly, got {margin}')
    report = check_design(controller, sheep_xy, dog_xy, p1=np.inf, p2=np.inf)
    p1 = max(floor, margin * report.p1_lower)
    right = _right_side(*_herding_values(controller, sheep_xy, dog_xy))
    p2 = max(floor, margin * p2_lower_bound(*right, p1))
    if ceiling is not None and max(p1, p2) > ceiling:
        raise ValueError(f'conditions need p1 = {p1:.3g}, p2 = {p2:.3g}, above ceiling {ceiling}')
    return float(p1), float(p2)
