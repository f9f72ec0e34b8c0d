"""The centralized CBF-QP split among the dogs: each dog solves a QP over its own velocity.

The paper's QP is min sum_k |u_k - n_k|^2 subject to rows A u <= b over every dog's
velocity.  Most rows involve one dog only: its collision rows (a sheep's modelled
motion does not depend on the other dogs' commands), its walls, its speed octagon
and box.  Those are the dog's **local rows**: it holds them exactly, on any
network, after any number of iterations.  The zone and pen rows of a sheep involve
every dog (each dog's push enters the sheep's acceleration): they are the
**coupled rows**.  Rows shared by a few dogs for safety (dog-dog separation) are
**split**: each of the k dogs in the row holds its own part against b / k, the
equal split of decentralized safety certificates, so teammates stay apart even when
no message arrives (more conservative than the centralized row).

How the coupled rows are agreed on (``SharingADMM``) is the sharing form of ADMM
(Boyd et al., Distributed Optimization and Statistical Learning via ADMM, sec. 7.3):
with x_k = C_k u_k, dog k's contribution to the coupled rows (C_k its columns of
the normalised coupled rows) and g the rows' indicator (hard rows) or slack price
(soft rows) of the sum, the problem is min sum_k f_k(x_k) + g(sum_k x_k), and one
iteration is

    u_k  <- argmin_{u in U_k} |u - n_k|^2 + rho/2 |C_k u - C_k u_k + xbar - zbar + w|^2
    zbar <- argmin_z g(N z) + N rho/2 |z - w - xbar|^2        (row by row, closed form)
    w    <- w + xbar - zbar

with N dogs, xbar the mean contribution and U_k the dog's local rows.  ADMM
converges to the centralized optimum (the problem is convex and the local QPs are
solved exactly); each iteration a dog needs only its teammates' proposals u_j (it
sees every pose, so it computes every C_j itself).  Best-response iterations
(Jacobi, Gauss-Seidel: each dog optimal with the others' proposals held fixed) do
not: they stop at the first point where no dog alone can do better, e.g. u = (2, 0)
for min u1^2 + u2^2 s.t. u1 + u2 >= 2, cost 4 against the optimum's 2.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from herding_ros.core.qp import INF

#: Normalised rows are held to this (m/s): below the centralized QP's own tolerance.
FEASIBLE = 1e-9

#: ADMM penalty: the local objective's Hessian is 2 I; rho of the same order keeps
#: both residuals falling together on the unit-norm rows.
RHO = 2.0
#: Residual balancing: rho is rebalanced when one residual is this many times the other,
#: within this range (a soft row's high slack price wants a high rho).
BALANCE = 10.0
RHO_RANGE = (0.1, 1e3)
#: ... for this many rounds after a reset, then held (a rho that keeps moving can undo
#: ADMM's convergence).
BALANCED_ROUNDS = 100
#: Over-relaxation of the sharing step (Boyd et al. sec. 3.4.3): 1.5-1.8 is faster than 1.
RELAX = 1.6


@dataclass
class TeamRows:
    """One tick's rows split among the dogs (normalised to unit norm, as the QP does).

    ``coupled`` (R, 2m), ``b`` (R,), ``price`` (R,) slack price (0: hard) of the
    coupled rows; per dog k, ``local[k]`` = (G, h) of its local rows over u_k.
    ``nominal`` (m, 2) the nominal inside the box (the QP's ``u_nom``).  ``bound``:
    the coupled rows' own b where ``b`` is pulled inside it (None: ``b``).
    """

    coupled: np.ndarray
    b: np.ndarray
    price: np.ndarray
    local: list[tuple[np.ndarray, np.ndarray]]
    nominal: np.ndarray
    bound: np.ndarray | None = None
    _grams: np.ndarray | None = None
    _padded: tuple[np.ndarray, np.ndarray] | None = None
    _hessians: tuple | None = None
    _soft: np.ndarray | None = None

    @property
    def n_dogs(self) -> int:
        return len(self.local)

    def columns(self, k: int) -> np.ndarray:
        """Dog k's columns C_k of the coupled rows."""
        return self.coupled[:, 2 * k : 2 * k + 2]

    def grams(self) -> np.ndarray:
        """Every dog's C_k' C_k (m, 2, 2), computed once per tick."""
        if self._grams is None:
            C = self.coupled.reshape(len(self.b), self.n_dogs, 2)
            self._grams = np.einsum('rka,rkb->kab', C, C)
        return self._grams

    def hessians(self, rho: float) -> tuple[np.ndarray, np.ndarray]:
        """Every dog's local Hessian rho g_k + 2 I and its inverse (m, 2, 2), kept for
        the last rho (it changes only while ADMM balances its residuals)."""
        if self._hessians is None or self._hessians[0] != rho:
            H = rho * self.grams() + 2.0 * np.eye(2)
            det = H[:, 0, 0] * H[:, 1, 1] - H[:, 0, 1] * H[:, 1, 0]
            Hi = np.stack([H[:, 1, 1], -H[:, 0, 1], -H[:, 1, 0], H[:, 0, 0]], axis=1)
            self._hessians = (rho, H, Hi.reshape(-1, 2, 2) / det[:, None, None])
        return self._hessians[1], self._hessians[2]

    def soft_rows(self) -> np.ndarray:
        """Indices of the soft coupled rows (every coupled row has b < INF)."""
        if self._soft is None:
            self._soft = np.flatnonzero((self.price > 0) & (self.b < INF / 2))
        return self._soft

    def padded_local(self) -> tuple[np.ndarray, np.ndarray]:
        """Every dog's local rows as (m, L, 2) and (m, L), padded with rows 0 <= 1."""
        if self._padded is None:
            size = max((len(h) for _, h in self.local), default=0)
            G = np.zeros((self.n_dogs, size, 2))
            h = np.ones((self.n_dogs, size))
            for k, (G_k, h_k) in enumerate(self.local):
                G[k, : len(h_k)], h[k, : len(h_k)] = G_k, h_k
            self._padded = (G, h)
        return self._padded

    def hold_at(self, u: np.ndarray) -> bool:
        """Whether every row, coupled and local, holds at u (m, 2)."""
        if (self.coupled @ u.reshape(-1) > self.b + FEASIBLE).any():
            return False
        G, h = self.padded_local()
        return not ((G @ u[:, :, None])[:, :, 0] > h + FEASIBLE).any()

    def violation(self, u: np.ndarray) -> float:
        """Largest violation of a hard coupled row's own bound by u (m, 2) [m/s]."""
        bound = self.b if self.bound is None else self.bound
        excess = self.coupled @ u.reshape(-1) - bound
        hard = (self.price == 0) & (bound < INF / 2)
        return float(max(excess[hard].max(initial=0.0), 0.0))


def split_rows(
    A: np.ndarray,
    b: np.ndarray,
    price: np.ndarray,
    n_dogs: int,
    split: np.ndarray | None = None,
    box: float | None = None,
    nominal: np.ndarray | None = None,
    margin: float = 0.0,
) -> TeamRows:
    """Sort the rows A u <= b (row slack ``price``, 0 for hard) by the dogs they involve.

    ``split`` marks rows (hard) that every dog in them holds for its share b / k.
    ``box`` bounds each velocity component (four local rows per dog).  ``margin``
    [m/s] pulls every hard coupled row's b in (``TeamRows.bound`` keeps its own).

    Each dog's local rows are written straight into the padded (m, L, 2) array the
    rounds read, in row order with its box after them; ``local[k]`` is its unpadded
    part (a view).  Where the rows go depends only on which rows are live and which
    dogs they touch, the same tick after tick: that ``_Layout`` is worked out once.
    """
    A, b = np.asarray(A, float), np.asarray(b, float)
    R, m = len(b), n_dogs
    norms = np.sqrt(np.add.reduce(A * A, axis=1))  # np.linalg.norm(A, axis=1), bit for bit
    live = (norms > 1e-12) & (b < INF / 2)
    scale = 1.0 / np.where(live, norms, 1.0)
    An, bn = A * scale[:, None], b * scale
    touched = (An.reshape(R, m, 2) != 0).any(axis=2)
    split = np.zeros(R, bool) if split is None else np.asarray(split, bool)
    price = np.asarray(price, float)
    key = (m, box, live.tobytes(), touched.tobytes(), split.tobytes(), price.tobytes())
    layout = _LAYOUTS.get(key)
    if layout is None:
        if len(_LAYOUTS) >= 256:
            _LAYOUTS.clear()
        layout = _LAYOUTS[key] = _Layout.of(live, touched, split, price, box)
    G, h = layout.G.copy(), layout.h.copy()
    dog, row, at = layout.places
    G[dog, at] = An.reshape(R, m, 2)[row, dog]
    h[dog, at] = bn[row] / layout.shares
    local = [(G[k, :width], h[k, :width]) for k, width in enumerate(layout.widths)]
    u_nom = np.zeros((m, 2)) if nominal is None else np.asarray(nominal, float).reshape(-1, 2)
    if box is not None:
        u_nom = np.clip(u_nom, -box, box)
    bound = bn[layout.coupled]
    pulled = bound - margin * layout.hard
    return TeamRows(An[layout.coupled], pulled, layout.prices, local, u_nom, bound, _padded=(G, h))


@dataclass(frozen=True)
class _Layout:
    """Where one pattern of rows goes: the coupled rows (their prices, 1.0 where hard),
    each local entry's (dog, row, place) and share divisor (k for a row split among k
    dogs, else 1), the padded local arrays with the box rows in, each dog's width."""

    coupled: np.ndarray
    prices: np.ndarray
    hard: np.ndarray
    places: tuple[np.ndarray, np.ndarray, np.ndarray]
    shares: np.ndarray
    G: np.ndarray
    h: np.ndarray
    widths: tuple[int, ...]

    @classmethod
    def of(cls, live, touched, split, price, box) -> '_Layout':
        m = touched.shape[1]
        count = touched.sum(axis=1)
        is_local = live & ((count == 1) & (price == 0) | split)
        coupled = np.flatnonzero(live & ~is_local)
        dog, row = np.nonzero((is_local[:, None] & touched).T)  # by dog, then in row order
        own = np.bincount(dog, minlength=m)
        at = np.arange(len(dog)) - (np.cumsum(own) - own)[dog]
        extra = 0 if box is None else 4
        G = np.zeros((m, own.max(initial=0) + extra, 2))
        h = np.ones(G.shape[:2])
        if box is not None:
            k, j = np.repeat(np.arange(m), 4), np.tile(np.arange(4), m)
            G[k, own[k] + j] = np.tile(np.r_[np.eye(2), -np.eye(2)], (m, 1))
            h[k, own[k] + j] = box
        shares = np.where(split[row], np.maximum(count[row], 1), 1).astype(float)
        prices = price[coupled]
        prices.setflags(write=False)  # handed to every tick's TeamRows
        widths = tuple(int(w) + extra for w in own)
        return cls(coupled, prices, (prices == 0) * 1.0, (dog, row, at), shares, G, h, widths)


#: Layouts seen in this process, by pattern (a controller has a handful).
_LAYOUTS: dict[tuple, _Layout] = {}


def local_qp(H: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """argmin 1/2 u'Hu - q'u s.t. G u <= h over u in R^2, exactly; None if infeasible.

    In the plane the optimum's active set has at most two independent rows, so the
    optimum over a set of rows is the best feasible point among the free optimum, the
    optimum on each row's line and each pair of rows' corner (``_best_of``).  Rows are
    generated: start from the rows the free optimum breaks, add the ones the answer
    breaks; an answer that keeps every row is the optimum of all of them (it is
    optimal for fewer rows).
    """
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    Hi = np.array([[H[1, 1], -H[0, 1]], [-H[1, 0], H[0, 0]]]) / det  # 2 x 2: by hand
    u = Hi @ q
    if len(h) == 0:
        return u
    subset = np.zeros(len(h), bool)
    for _ in range(len(h)):
        broken = G @ u > h + FEASIBLE
        if not broken.any():
            return u
        if (broken & subset).any():
            return None  # the generated rows alone admit no point
        subset |= broken
        u = _best_of(H, Hi, q, G[subset], h[subset])
        if u is None:
            return None
    return u


#: Up to this many rows ``_best_of`` enumerates on Python floats: a handful of rows
#: is the common case, where numpy's per-call cost is most of the time.
SMALL = 4


def relaxed_local_qp(
    H: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, price: float
) -> np.ndarray:
    """argmin 1/2 u'Hu - q'u + price sum max(0, G u - h)^2: the command that breaks the
    rows least, for when they cannot all hold (the centralized QP's relaxation, in the
    plane).  Newton steps on the broken rows until that set repeats."""
    u = np.linalg.solve(H, q)
    broken = None
    for _ in range(len(h) + 2):
        now = G @ u > h
        if broken is not None and (now == broken).all():
            break
        broken = now
        Gb, hb = G[broken], h[broken]
        u = np.linalg.solve(H + 2.0 * price * Gb.T @ Gb, q + 2.0 * price * Gb.T @ hb)
    return u


def _best_of(H, Hi, q, G, h) -> np.ndarray | None:
    """The enumeration of ``local_qp`` over the rows (G, h)."""
    if len(h) <= SMALL:
        return _best_of_few(H, Hi, q, G, h)
    u0 = Hi @ q
    if (G @ u0 <= h + FEASIBLE).all():
        return u0
    Hg = G @ Hi  # (R, 2): rows of G H^-1
    denom = np.einsum('ij,ij->i', Hg, G)
    on_line = u0[None, :] - Hg * ((G @ u0 - h) / denom)[:, None]
    if len(h) == 1:  # the common case: one broken row, the optimum on its line
        return on_line[0]
    i, j = _pairs(len(h))
    det = G[i, 0] * G[j, 1] - G[i, 1] * G[j, 0]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    points = np.empty((len(h) + len(det), 2))
    points[: len(h)] = on_line
    points[len(h) :, 0] = (h[i] * G[j, 1] - h[j] * G[i, 1]) / det
    points[len(h) :, 1] = (G[i, 0] * h[j] - G[j, 0] * h[i]) / det
    feasible = (points @ G.T <= h + FEASIBLE).all(axis=1)
    if not feasible.any():
        return None
    points = points[feasible]
    cost = 0.5 * np.einsum('ij,jk,ik->i', points, H, points) - points @ q
    return points[int(np.argmin(cost))]


def _best_of_few(H, Hi, q, G, h) -> np.ndarray | None:
    """``_best_of`` on Python floats: the same candidates, order and choice."""
    (a, b), (c, d) = H.tolist()
    (ia, ib), (ic, id_) = Hi.tolist()
    q0, q1 = q.tolist()
    rows, hs = G.tolist(), h.tolist()

    def feasible(x: float, y: float) -> bool:
        return all(g0 * x + g1 * y <= r + FEASIBLE for (g0, g1), r in zip(rows, hs))

    x0, y0 = ia * q0 + ib * q1, ic * q0 + id_ * q1
    if feasible(x0, y0):
        return np.array([x0, y0])
    points = []
    for (g0, g1), r in zip(rows, hs):  # the optimum on each row's line
        hg0, hg1 = g0 * ia + g1 * ic, g0 * ib + g1 * id_
        t = (g0 * x0 + g1 * y0 - r) / (hg0 * g0 + hg1 * g1)
        points.append((x0 - hg0 * t, y0 - hg1 * t))
    if len(rows) == 1:
        return np.array(points[0])
    for i in range(len(rows)):  # each pair's corner
        for j in range(i + 1, len(rows)):
            (gi0, gi1), (gj0, gj1) = rows[i], rows[j]
            det = gi0 * gj1 - gi1 * gj0
            if abs(det) > 1e-12:
                points.append(
                    ((hs[i] * gj1 - hs[j] * gi1) / det, (gi0 * hs[j] - gj0 * hs[i]) / det)
                )
    best, lowest = None, math.inf
    for x, y in points:
        if feasible(x, y):
            cost = 0.5 * (x * (a * x + b * y) + y * (c * x + d * y)) - (q0 * x + q1 * y)
            if cost < lowest:
                best, lowest = (x, y), cost
    return None if best is None else np.array(best)


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of n rows (the corners ``_best_of`` tries)."""
    return np.triu_indices(n, 1)


def share(
    a: np.ndarray,
    b: np.ndarray,
    price: np.ndarray,
    n: int,
    rho: float,
    soft: np.ndarray | None = None,
) -> np.ndarray:
    """zbar of ADMM's sharing step, row by row: argmin_z g(n z) + n rho/2 (z - a)^2.

    Hard rows: the sum at most b (z <= b / n).  Soft rows: the slack t = n z - b costs
    price (t^2 + t) for t > 0, the QP's slack cost on unit-norm rows.  Rows left out
    (b = INF) take the free value.  ``soft``: the indices of the soft rows with
    b < INF, if the caller has them (``TeamRows.soft_rows``).
    """
    out = np.minimum(a, b / n)  # hard rows; a row left out keeps a
    if soft is None:
        soft = np.flatnonzero((price > 0) & (b < INF / 2))
    if len(soft):
        c, bs, p = rho / n, b[soft], price[soft]
        tf = n * a[soft] - bs
        t = np.where(tf <= 0, tf, np.maximum((c * tf - p) / (2 * p + c), 0.0))
        out[soft] = (t + bs) / n
    return out


class SharingADMM:
    """One dog's copy of the team's ADMM state: its view of every proposal, zbar, w.

    Each dog keeps its own copy; on a perfect network every copy is the same.  The
    state carries from tick to tick (warm start): the rows change little in one tick.
    """

    def __init__(self, k: int, n_dogs: int, n_rows: int, relax: float | None = None) -> None:
        self.k, self.n_dogs, self.rho = k, n_dogs, RHO
        #: Price of a broken local row when they cannot all hold (None: the dog stops).
        self.relax = relax
        self.relaxations = 0  # local QPs answered by the relaxation
        self.residuals = (math.inf, math.inf)  # primal and dual of the last round [m/s]
        self.proposals = np.zeros((n_dogs, 2))
        self.zbar = np.zeros(n_rows)
        self.w = np.zeros(n_rows)
        self.rounds = 0

    def reset(self) -> None:
        self.rho, self.rounds, self.residuals = RHO, 0, (math.inf, math.inf)
        self.proposals[:] = 0.0
        self.zbar[:] = 0.0
        self.w[:] = 0.0

    def follow(self, other: 'SharingADMM') -> None:
        """Take another copy's state (the same proposals reached both)."""
        self.proposals[:] = other.proposals
        self.zbar, self.w = other.zbar.copy(), other.w.copy()
        self.rho, self.rounds, self.residuals = other.rho, other.rounds, other.residuals

    def settle(self, rows: TeamRows, u: np.ndarray) -> None:
        """Take u (m, 2) as the tick's agreed answer: ADMM's fixed point when no coupled
        row is active there (zbar the mean contribution, no dual)."""
        self.proposals[:] = u
        self.zbar = rows.coupled @ u.reshape(-1) / self.n_dogs
        self.w = np.zeros_like(self.zbar)

    def propose(self, rows: TeamRows) -> np.ndarray | None:
        """This dog's u_k from its view (None: its local rows cannot all hold and ``relax``
        is None; with a price, the command that breaks them least)."""
        k, P = self.k, self.proposals
        s = self.zbar - self.w - rows.coupled @ P.reshape(-1) / self.n_dogs
        # v = C_k u_k + s, so C_k' v = g_k u_k + C_k' s (g_k = C_k' C_k)
        q = 2.0 * rows.nominal[k] + self.rho * (rows.grams()[k] @ P[k] + s @ rows.columns(k))
        H, _ = rows.hessians(self.rho)
        return self._local(H[k], q, *rows.local[k])

    def _local(self, H, q, G, h) -> np.ndarray | None:
        u = local_qp(H, q, G, h)
        if u is None and self.relax is not None:
            self.relaxations += 1
            return relaxed_local_qp(H, q, G, h, self.relax)
        return u

    def propose_all(self, rows: TeamRows) -> tuple[np.ndarray, np.ndarray]:
        """Every dog's ``propose`` from this one copy, at once: on a perfect network
        every dog's copy is this one.  (m, 2) proposals (zero where a dog's local rows
        cannot all hold and ``relax`` is None) and the (m,) mask of those dogs."""
        m, P = self.n_dogs, self.proposals
        xbar = rows.coupled @ P.reshape(-1) / m
        s = self.zbar - self.w - xbar  # v_k = C_k u_k + s, so C_k' v_k = g_k u_k + C_k' s
        g = rows.grams()
        q = 2.0 * rows.nominal + self.rho * (
            (g @ P[:, :, None])[:, :, 0] + (s @ rows.coupled).reshape(m, 2)
        )
        H, Hi = rows.hessians(self.rho)
        u = (Hi @ q[:, :, None])[:, :, 0]
        G, h = rows.padded_local()
        broken = ((G @ u[:, :, None])[:, :, 0] - h).max(axis=1, initial=-1.0) > FEASIBLE
        failed = np.zeros(m, bool)
        if not broken.any():
            return u, failed
        for k in np.flatnonzero(broken):  # the free optimum breaks a local row
            u_k = self._local(H[k], q[k], *rows.local[k])
            failed[k] = u_k is None
            u[k] = 0.0 if u_k is None else u_k
        return u, failed

    def agree(self, rows: TeamRows, proposals: np.ndarray) -> None:
        """The sharing and dual steps once the round's proposals are in, then rho
        rebalanced (Boyd et al. sec. 3.4.1): doubled while the rows' residual is ten
        times the dual one, halved in the opposite case, w rescaled with it.  Every copy
        sees the same residuals on a perfect network, so the copies stay equal."""
        self.proposals[:] = proposals
        xbar = rows.coupled @ proposals.reshape(-1) / self.n_dogs
        zbar_old = self.zbar
        relaxed = RELAX * xbar + (1.0 - RELAX) * zbar_old
        self.zbar = share(
            self.w + relaxed, rows.b, rows.price, self.n_dogs, self.rho, rows.soft_rows()
        )
        self.w = self.w + relaxed - self.zbar
        self.rounds += 1
        primal = np.linalg.norm(xbar - self.zbar)
        dual = self.rho * np.linalg.norm(self.zbar - zbar_old)
        self.residuals = (primal, dual)  # ADMM's stopping test (Boyd et al. sec. 3.3.1)
        if self.rounds > BALANCED_ROUNDS:
            return
        if primal > BALANCE * dual and self.rho < RHO_RANGE[1]:
            self.rho, self.w = 2.0 * self.rho, 0.5 * self.w
        elif dual > BALANCE * primal and self.rho > RHO_RANGE[0]:
            self.rho, self.w = 0.5 * self.rho, 2.0 * self.w
