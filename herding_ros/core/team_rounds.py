"""The perfect network's ADMM rounds, compiled: a tick's rounds in one call.

On a perfect network in simulation every dog's copy of the ADMM state is the same,
so one copy proposes for every dog (``SharingADMM.propose_all``) and agrees
(``SharingADMM.agree``).  A round is a few small matrix products, and in numpy
their per-call cost, not the arithmetic, is the round's cost: twenty rounds cost
several centralized ticks.  Here the same round is written once in CasADi, with
every dog's free local optimum (the local QP's answer whenever it keeps the dog's
local rows), the sharing step, the dual step and the residual balancing of rho,
and ``mapaccum`` chains ``iterations`` of them into one generated C function.

What the free optimum cannot do is a local QP with an active local row.  Each
round reports the largest local row its free optimum breaks; the rounds are taken
up to the first that breaks one, and the tick's remaining rounds run in numpy
(``propose_all``, which solves the dogs' local QPs exactly: an active local row
tends to stay active for the tick).  The answer is the numpy rounds' answer up to
rounding (tested).

Sizes are padded (coupled rows to the next power of two with rows 0 <= 1, local
rows likewise) so that the rows a tick drops or adds do not each compile a
function of their own; a padded row stays at zero in every round.  A call runs at
most ``CHUNK`` rounds, so a round that breaks a local row wastes at most a chunk.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.team_qp import (
    BALANCE,
    BALANCED_ROUNDS,
    FEASIBLE,
    RELAX,
    RHO_RANGE,
    SharingADMM,
    TeamRows,
)

#: Rounds per call: a tick's default rounds in one call, more in several.
CHUNK = 20


def _padded(n: int) -> int:
    """The next power of two at or above n (0 stays 0)."""
    return 0 if n == 0 else 1 << (n - 1).bit_length()


def _round(n_rows: int, n_dogs: int, n_local: int) -> ca.Function:
    """One round of ``propose_all`` (free optima) and ``agree`` as an SX function.

    state = [P (2m), zbar (R), w (R), rho, rounds] -> state', [broken, primal, dual];
    ``broken`` is the largest G u - h of the free optima over every dog's local rows.
    """
    R, m, L = n_rows, n_dogs, n_local
    x = ca.SX.sym('state', 2 * m + 2 * R + 2)
    C = ca.SX.sym('coupled', R, 2 * m)
    b, price = ca.SX.sym('b', R), ca.SX.sym('price', R)
    nominal = ca.SX.sym('nominal', 2 * m)
    G, h = ca.SX.sym('G', 2, m * L), ca.SX.sym('h', m * L)
    P, zbar, w = x[: 2 * m], x[2 * m : 2 * m + R], x[2 * m + R : 2 * m + 2 * R]
    rho, rounds = x[2 * m + 2 * R], x[2 * m + 2 * R + 1]
    s = zbar - w - C @ P / m
    Cs = C.T @ s
    u, broken = [], -1.0
    for k in range(m):
        Ck = C[:, 2 * k : 2 * k + 2]
        g = Ck.T @ Ck
        q = 2.0 * nominal[2 * k : 2 * k + 2] + rho * (
            g @ P[2 * k : 2 * k + 2] + Cs[2 * k : 2 * k + 2]
        )
        H = rho * g + 2.0 * ca.SX.eye(2)
        det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
        u_k = ca.vertcat(H[1, 1] * q[0] - H[0, 1] * q[1], H[0, 0] * q[1] - H[1, 0] * q[0]) / det
        for j in range(k * L, (k + 1) * L):
            broken = ca.fmax(broken, G[0, j] * u_k[0] + G[1, j] * u_k[1] - h[j])
        u.append(u_k)
    u = ca.vertcat(*u)
    xbar = C @ u / m
    relaxed = RELAX * xbar + (1.0 - RELAX) * zbar
    a = w + relaxed
    c, tf = rho / m, m * a - b
    t = ca.if_else(tf <= 0, tf, ca.fmax((c * tf - price) / (2 * price + c), 0.0))
    z = ca.if_else(price > 0, (t + b) / m, ca.fmin(a, b / m))
    w = w + relaxed - z
    primal, dual = ca.norm_2(xbar - z), rho * ca.norm_2(z - zbar)
    rounds = rounds + 1
    balancing = rounds <= BALANCED_ROUNDS
    up = ca.logic_and(balancing, ca.logic_and(primal > BALANCE * dual, rho < RHO_RANGE[1]))
    down = ca.logic_and(balancing, ca.logic_and(dual > BALANCE * primal, rho > RHO_RANGE[0]))
    down = ca.logic_and(ca.logic_not(up), down)
    scale = ca.if_else(up, 2.0, ca.if_else(down, 0.5, 1.0))
    out = ca.vertcat(u, z, w / scale, rho * scale, rounds)
    return ca.Function(
        'team_round',
        [x, C, b, price, nominal, G, h],
        [out, ca.vertcat(broken, primal, dual)],
    )


@functools.lru_cache(maxsize=32)
def compiled_rounds(
    n_rows: int, n_dogs: int, n_local: int, iterations: int, compile: str | bool = 'auto'
) -> 'CompiledRounds':
    """The rounds function for these (padded) sizes, built and compiled once."""
    return CompiledRounds(n_rows, n_dogs, n_local, iterations, compile)


class CompiledRounds:
    """``iterations`` free rounds of one copy in one call, for padded sizes."""

    def __init__(
        self, n_rows: int, n_dogs: int, n_local: int, iterations: int, compile='auto'
    ) -> None:
        self.R, self.m, self.L, self.K = n_rows, n_dogs, n_local, iterations
        one = _round(n_rows, n_dogs, n_local)
        chain = one.mapaccum('team_rounds', iterations, [0], [0])
        args = [ca.MX.sym(one.name_in(i), one.sparsity_in(i)) for i in range(one.n_in())]
        fn = ca.Function('team_rounds', args, chain(*args))
        fn, self.compiled = maybe_compile(fn, compile)
        self._fn = BufferedFunction(fn)

    def load(self, rows: TeamRows) -> None:
        """Write one tick's rows into the inputs (padded rows hold 0 <= 1)."""
        R, m, L = len(rows.b), self.m, self.L
        inputs = self._fn.inputs
        C = np.zeros((self.R, 2 * m))
        C[:R] = rows.coupled
        inputs[1][:] = C.ravel(order='F')
        inputs[2][:] = 1.0
        inputs[2][:R] = rows.b
        inputs[3][:] = 0.0
        inputs[3][:R] = rows.price
        inputs[4][:] = rows.nominal.reshape(-1)
        G, h = rows.padded_local()
        Gp, hp = np.zeros((m, L, 2)), np.ones((m, L))
        Gp[:, : G.shape[1]], hp[:, : h.shape[1]] = G, h
        inputs[5][:] = Gp.reshape(-1)
        inputs[6][:] = hp.reshape(-1)

    def run(self, copy: SharingADMM, n_coupled: int) -> tuple[np.ndarray, np.ndarray]:
        """From ``copy``'s state: every round's state (K, size) and [broken, primal,
        dual] (K, 3), the rows' padding still in."""
        m, R = self.m, self.R
        state = self._fn.inputs[0]
        state[: 2 * m] = copy.proposals.reshape(-1)
        state[2 * m : 2 * m + R] = 0.0
        state[2 * m : 2 * m + n_coupled] = copy.zbar
        state[2 * m + R : 2 * m + 2 * R] = 0.0
        state[2 * m + R : 2 * m + R + n_coupled] = copy.w
        state[-2:] = copy.rho, copy.rounds
        states, diag = self._fn()
        return states.reshape(self.K, -1), diag.reshape(self.K, 3)

    def take(self, copy: SharingADMM, state: np.ndarray, diag: np.ndarray, n_coupled: int):
        """Set ``copy`` to a round's ``state`` and its residuals from ``diag``."""
        m, R = self.m, self.R
        copy.proposals[:] = state[: 2 * m].reshape(m, 2)
        copy.zbar = state[2 * m : 2 * m + n_coupled].copy()
        copy.w = state[2 * m + R : 2 * m + R + n_coupled].copy()
        copy.rho, copy.rounds = float(state[-2]), int(round(state[-1]))
        copy.residuals = (float(diag[1]), float(diag[2]))


def shared_rounds(
    copy: SharingADMM,
    rows: TeamRows,
    iterations: int,
    tolerance: float = 0.0,
    compile: str | bool = 'auto',
) -> tuple[np.ndarray, bool]:
    """``iterations`` rounds of one copy that every dog follows (a perfect network),
    compiled where the dogs' free optima keep their local rows and in numpy for a
    round where one does not; stops early once both residuals are below
    ``tolerance``.  (proposals (m, 2), whether a dog's local rows failed)."""
    n_coupled, m = len(rows.b), rows.n_dogs
    n_local = rows.padded_local()[1].shape[1]
    chunk = min(iterations, CHUNK)
    fn = compiled_rounds(_padded(n_coupled), m, _padded(n_local), chunk, compile)
    fn.load(rows)
    done, failed = 0, False
    while done < iterations:
        states, diag = fn.run(copy, n_coupled)
        left = min(iterations - done, chunk)
        broken = diag[:left, 0] > FEASIBLE
        stopped = np.maximum(diag[:left, 1], diag[:left, 2]) < tolerance
        free = int(np.argmax(broken)) if broken.any() else left
        if stopped[:free].any():
            r = int(np.argmax(stopped))
            fn.take(copy, states[r], diag[r], n_coupled)
            return copy.proposals.copy(), failed
        if free:
            fn.take(copy, states[free - 1], diag[free - 1], n_coupled)
            done += free
        if free < left:
            break  # a local row is active: it tends to stay so for the tick
    for _ in range(done, iterations):  # numpy, which solves the dogs' local QPs exactly
        own, stranded = copy.propose_all(rows)
        failed |= bool(stranded.any())
        copy.agree(rows, own)
        if max(copy.residuals) < tolerance:
            break
    return copy.proposals.copy(), failed
