"""A dog's local QP in a compiled graph: its rows' polygon once per tick, O(L) per round.

Within a tick a dog's local rows (collision rows, walls, speed octagon and box) stay
the same while ADMM's rounds move only the local QP's linear term q.  The QP

    min 1/2 u'Hu - q'u  s.t.  G u <= h   (u in the plane)

has its optimum at the free optimum, on one row's line, or at a corner of two rows.
What does not depend on q is worked out once per tick in numpy (``local_polygon``):
each row's feasible segment on its line, the segment's end corners and the row that
makes each, and whether the rows admit a point at all.  A round then tries, in the
graph (``local_optimum``), each candidate with its proof of optimality (the KKT
conditions: feasible, multipliers >= 0), which makes it the unique optimum that
``team_qp.local_qp`` finds by enumeration.  A candidate not proved (a corner where
more than two rows meet, degenerate rows) leaves the round ``unresolved``: numpy's.

Every row is checked with ``team_qp.FEASIBLE`` slack, as ``local_qp`` checks it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from herding_ros.core.team_qp import FEASIBLE

#: Rows whose directions differ by less than this are parallel (no corner).
PARALLEL = 1e-12

#: Per row slot: its row (gx, gy, h), a point on its line and its feasible segment
#: (p0x, p0y, t_min, t_max along (-gy, gx)), and the corners at either end of the
#: segment (cx, cy, the other row's gx, gy, whether the corner exists).
FIELDS = 17


def local_polygon(G: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The per-tick geometry of local rows G (..., L, 2) (zero rows pad), h (..., L):
    (FIELDS, ...*L) slots for the graph, and (...) whether the rows admit no point."""
    L = h.shape[-1]
    if L == 0:  # no local rows: nothing to keep
        return np.zeros((FIELDS, 0)), np.zeros(h.shape[:-1], bool)
    live = np.abs(G).sum(axis=-1) > 0
    d = np.stack([-G[..., 1], G[..., 0]], axis=-1)  # along each row's line
    norm2 = np.where(live, (G * G).sum(axis=-1), 1.0)  # a split row's part is not unit
    p0 = G * (h / norm2)[..., None]  # the line's point nearest the origin
    a = np.einsum('...ic,...jc->...ji', G, d)  # a[j, i]: row i along line j
    gap = h[..., None, :] - np.einsum('...ic,...jc->...ji', G, p0)  # h_i - g_i p0_j
    slack = gap + FEASIBLE
    up, down = a > PARALLEL, a < -PARALLEL
    safe = np.where(up | down, a, 1.0)
    t_hi = np.where(up, slack / safe, np.inf)
    t_lo = np.where(down, slack / safe, -np.inf)
    i_hi, i_lo = t_hi.argmin(axis=-1), t_lo.argmax(axis=-1)
    t_max, t_min = t_hi.min(axis=-1), t_lo.max(axis=-1)
    parallel_ok = np.where(up | down, True, slack >= 0).all(axis=-1)
    segment = live & parallel_ok & (t_min <= t_max)
    out = np.zeros((FIELDS, *h.shape))
    out[0], out[1], out[2] = G[..., 0], G[..., 1], h
    out[3], out[4] = p0[..., 0], p0[..., 1]
    out[5] = np.where(segment, np.maximum(t_min, -1e300), 1.0)  # empty: [1, 0]
    out[6] = np.where(segment, np.minimum(t_max, 1e300), 0.0)
    ratio = (gap / safe).reshape(-1, L, L)
    rows, lines = np.arange(len(ratio))[:, None], np.arange(L)[None, :]
    flat_G = G.reshape(-1, L, 2)
    for base, i, end in ((7, i_lo, t_min), (12, i_hi, t_max)):
        ok = segment & np.isfinite(end)
        exact = ratio[rows, lines, i.reshape(-1, L)].reshape(i.shape)[..., None]
        corner = p0 + exact * d  # on both lines (without the slack)
        other = flat_G[rows, i.reshape(-1, L)].reshape(G.shape)
        out[base], out[base + 1] = np.where(ok, corner[..., 0], 0), np.where(ok, corner[..., 1], 0)
        out[base + 2], out[base + 3] = other[..., 0], other[..., 1]
        out[base + 4] = ok
    return out.reshape(FIELDS, -1), live.any(axis=-1) & ~segment.any(axis=-1)


def _slot_candidates() -> ca.Function:
    """One row slot's candidates for the local QP with Hessian H and linear term q:
    the free optimum's excess over the row, and (proved (3), points (2 x 3)) for the
    optimum on its line and its segment's two end corners."""
    H, q, slot = ca.SX.sym('H', 2, 2), ca.SX.sym('q', 2), ca.SX.sym('slot', FIELDS)
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    Hi = ca.vertcat(ca.horzcat(H[1, 1], -H[0, 1]), ca.horzcat(-H[1, 0], H[0, 0])) / det
    u0 = Hi @ q
    g, p0 = slot[0:2], slot[3:5]
    Hg = Hi @ g
    excess = ca.dot(g, u0) - slot[2]
    on_line = u0 - Hg * (excess / ca.fmax(ca.dot(g, Hg), 1e-300))
    t = ca.dot(ca.vertcat(-g[1], g[0]), on_line - p0) / ca.fmax(ca.dot(g, g), 1e-300)
    inside = ca.logic_and(t >= slot[5], t <= slot[6])
    proved, points = [ca.logic_and(excess > FEASIBLE, inside)], [on_line]
    for base in (7, 12):
        c = slot[base : base + 2]
        gi = slot[base + 2 : base + 4]
        cross = g[0] * gi[1] - gi[0] * g[1]
        safe = ca.if_else(ca.fabs(cross) > PARALLEL, cross, 1.0)
        r = q - H @ c  # = l_j g + l_i g_i at the optimum
        l_j = (r[0] * gi[1] - gi[0] * r[1]) / safe
        l_i = (g[0] * r[1] - g[1] * r[0]) / safe
        ok = ca.logic_and(slot[base + 4] > 0.5, ca.fabs(cross) > PARALLEL)
        proved.append(ca.logic_and(ok, ca.logic_and(l_j >= 0, l_i >= 0)))
        points.append(c)
    return ca.Function(
        'local_slot',
        [H, q, slot],
        [excess, ca.vertcat(*proved), ca.horzcat(*points)],
        ['H', 'q', 'slot'],
        ['excess', 'proved', 'points'],
    )


def _candidates(n_local: int) -> ca.Function:
    """(H, q, slots) -> [u; unresolved] from the slots' candidates (their mean: every
    proved candidate is the unique optimum)."""
    H, q = ca.MX.sym('H', 2, 2), ca.MX.sym('q', 2)
    slots = ca.MX.sym('slots', FIELDS, n_local)
    _, proved, points = _slot_candidates().map(n_local)(H, q, slots)
    flags = ca.vec(proved)
    count = ca.sum1(flags)
    u = (points @ flags) / ca.fmax(count, 1.0)
    return ca.Function('local_candidates', [H, q, slots], [ca.vertcat(u, count < 0.5)])


def local_optimum_function(n_local: int) -> ca.Function:
    """(H, q, slots (FIELDS x L), empty) -> (u, unresolved): the local QP's optimum
    where a candidate proves it, zero for rows that admit no point (``empty``), and
    ``unresolved`` 1 where neither (the round is numpy's).

    Candidates: the free optimum H^-1 q; the optimum on the line of a row the free
    optimum breaks (its multiplier is then positive), inside that row's segment; each
    segment end's corner with both multipliers >= 0.  The slots are mapped, not
    unrolled, so the generated code stays small for any number of rows, and their
    candidates are evaluated only when the free optimum breaks a row (a short-circuit
    switch): most rounds need no more.
    """
    H, q = ca.MX.sym('H', 2, 2), ca.MX.sym('q', 2)
    slots, empty = ca.MX.sym('slots', FIELDS, n_local), ca.MX.sym('empty')
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    u0 = ca.vertcat(H[1, 1] * q[0] - H[0, 1] * q[1], H[0, 0] * q[1] - H[1, 0] * q[0]) / det
    if n_local == 0:
        return ca.Function('local_optimum', [H, q, slots, empty], [u0, ca.MX(0)])
    excess = slots[0, :] * u0[0] + slots[1, :] * u0[1] - slots[2, :]
    free = ca.logic_and(ca.mmax(excess) <= FEASIBLE, empty < 0.5)
    quick = ca.vertcat(ca.if_else(empty > 0.5, ca.MX.zeros(2), u0), 0)  # no point: zero
    found = ca.if_else(
        ca.logic_or(free, empty > 0.5), quick, _candidates(n_local)(H, q, slots), True
    )
    return ca.Function(
        'local_optimum',
        [H, q, slots, empty],
        [found[:2], found[2]],
        ['H', 'q', 'slots', 'empty'],
        ['u', 'unresolved'],
    )
