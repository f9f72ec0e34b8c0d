"""The team's ADMM rounds, compiled: a tick's rounds in one call.

A round is a few small matrix products, and in numpy their per-call cost, not the
arithmetic, is the round's cost: twenty rounds cost several centralized ticks.  Here
the same round (``SharingADMM.propose_all``/``propose`` and ``agree``: every dog's
local QP, the sharing step, the dual step and the residual balancing of rho) is
written once in CasADi, and ``mapaccum`` chains a chunk of them into one generated C
function.  Two places run them:

* ``shared_rounds``: the perfect network in simulation, where every dog's copy of the
  state is the same and one copy proposes for every dog;
* ``own_rounds``: a ROS process running one dog, whose teammates' proposals (heard
  before the tick) are held through the tick's rounds.

A dog's local QP is solved in the graph where a candidate proves its optimum
(``local_polygon``); where none does, that round runs in numpy (exact ``local_qp``,
or the relaxation), and the compiled rounds resume after it.  The answer is the
numpy rounds' answer up to rounding (tested).

Sizes are padded (coupled and local rows to the next power of two, with rows
0 <= 1) so that the rows a tick drops or adds do not each compile a function of
their own; a padded row stays at zero in every round.  A call runs at most
``CHUNK`` rounds, so a round left to numpy wastes at most a chunk.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.local_polygon import FIELDS, local_optimum_function, local_polygon
from herding_ros.core.team_qp import (
    BALANCE,
    BALANCED_ROUNDS,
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


def _agree(xbar, zbar, w, rho, rounds, b, price, m):
    """``SharingADMM.agree`` and ``share``: the sharing step (hard rows capped, soft rows
    at their slack price), the dual step, rho rebalanced in the first rounds.  Returns
    (zbar, w, rho, rounds, primal, dual)."""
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
    return z, w / scale, rho * scale, rounds, primal, dual


def _state(n_u: int, R: int):
    """The round's state [u (n_u), zbar (R), w (R), rho, rounds] and its parts."""
    x = ca.MX.sym('state', n_u + 2 * R + 2)
    return x, x[:n_u], x[n_u : n_u + R], x[n_u + R : n_u + 2 * R], x[-2], x[-1]


def _proposals(grams, P, Cs, nominal, rho, slots, empty, n_dogs: int, n_local: int):
    """Every dog's local QP of ``SharingADMM.propose`` at once: H_k = rho g_k + 2 I,
    q_k = 2 n_k + rho (g_k u_k + C_k' s), mapped over the dogs.  ``grams`` (2, 2m),
    ``P``, ``Cs``, ``nominal`` (2, m).  Returns (u (2m), any unresolved)."""
    m = n_dogs
    H = rho * grams + ca.repmat(2.0 * ca.DM.eye(2), 1, m)
    gP = grams[:, 0::2] * ca.repmat(P[0, :], 2, 1) + grams[:, 1::2] * ca.repmat(P[1, :], 2, 1)
    q = 2.0 * nominal + rho * (gP + Cs)
    u, unresolved = local_optimum_function(n_local).map(m)(H, q, slots, empty)
    return ca.vec(u), ca.mmax(unresolved)


def _every_dog_round(n_rows: int, n_dogs: int, n_local: int) -> ca.Function:
    """One round of ``propose_all`` and ``agree``.

    state = [P (2m), zbar (R), w (R), rho, rounds] -> state', [unresolved, stranded,
    primal, dual]: whether some dog's local QP was left to numpy, or had no point.
    """
    R, m, L = n_rows, n_dogs, n_local
    x, P, zbar, w, rho, rounds = _state(2 * m, R)
    C, grams = ca.MX.sym('coupled', R, 2 * m), ca.MX.sym('grams', 2, 2 * m)
    b, price = ca.MX.sym('b', R), ca.MX.sym('price', R)
    nominal = ca.MX.sym('nominal', 2 * m)
    slots, empty = ca.MX.sym('local', FIELDS, m * L), ca.MX.sym('empty', 1, m)
    Cs = C.T @ (zbar - w - C @ P / m)
    shaped = (ca.reshape(v, 2, m) for v in (P, Cs, nominal))
    u, unresolved = _proposals(grams, *shaped, rho, slots, empty, m, L)
    xbar = C @ u / m
    z, w, rho, rounds, primal, dual = _agree(xbar, zbar, w, rho, rounds, b, price, m)
    names = ['state', 'coupled', 'grams', 'b', 'price', 'nominal', 'local', 'empty']
    return ca.Function(
        'team_round',
        [x, C, grams, b, price, nominal, slots, empty],
        [ca.vertcat(u, z, w, rho, rounds), ca.vertcat(unresolved, ca.mmax(empty), primal, dual)],
        names,
        ['next', 'diagnostics'],
    )


def _one_dog_round(n_rows: int, n_local: int) -> ca.Function:
    """One round of one dog's ``propose`` and ``agree``: what a dog's own process runs.
    The teammates' contribution C_-k u_-k is ``before`` when it proposes (the round's
    own input: a tick's first round proposes on the last tick's view) and ``others``
    when it agrees (what it heard before the tick, held).

    state = [u_k (2), zbar (R), w (R), rho, rounds] -> state', [unresolved, stranded,
    primal, dual].
    """
    R, L = n_rows, n_local
    x, u, zbar, w, rho, rounds = _state(2, R)
    Ck, others = ca.MX.sym('columns', R, 2), ca.MX.sym('others', R)
    before = ca.MX.sym('before', R)
    b, price = ca.MX.sym('b', R), ca.MX.sym('price', R)
    nominal, m = ca.MX.sym('nominal', 2), ca.MX.sym('n_dogs')
    slots, empty = ca.MX.sym('local', FIELDS, L), ca.MX.sym('empty')
    s = zbar - w - (before + Ck @ u) / m
    u, unresolved = _proposals(Ck.T @ Ck, u, Ck.T @ s, nominal, rho, slots, empty, 1, L)
    xbar = (others + Ck @ u) / m
    z, w, rho, rounds, primal, dual = _agree(xbar, zbar, w, rho, rounds, b, price, m)
    names = ['state', 'columns', 'before', 'others', 'b', 'price', 'nominal', 'n_dogs']
    names += ['local', 'empty']
    return ca.Function(
        'team_own_round',
        [x, Ck, before, others, b, price, nominal, m, slots, empty],
        [ca.vertcat(u, z, w, rho, rounds), ca.vertcat(unresolved, empty, primal, dual)],
        names,
        ['next', 'diagnostics'],
    )


@functools.lru_cache(maxsize=32)
def compiled_rounds(
    n_rows: int, n_dogs: int | None, n_local: int, iterations: int, compile: str | bool = 'auto'
) -> 'CompiledRounds':
    """The rounds function for these (padded) sizes, built and compiled once; every
    dog's (``n_dogs`` given) or one dog's (None)."""
    return CompiledRounds(n_rows, n_dogs, n_local, iterations, compile)


class CompiledRounds:
    """``iterations`` rounds of one copy in one call, for padded sizes: every
    dog's proposals (``n_dogs`` given) or one dog's (None)."""

    def __init__(
        self, n_rows: int, n_dogs: int | None, n_local: int, iterations: int, compile='auto'
    ) -> None:
        self.R, self.m, self.L, self.K = n_rows, n_dogs, n_local, iterations
        if n_dogs is None:
            one, self.n_u = _one_dog_round(n_rows, n_local), 2
        else:
            one, self.n_u = _every_dog_round(n_rows, n_dogs, n_local), 2 * n_dogs
        chain = one.mapaccum(one.name() + 's', iterations, [0], [0])
        args = [ca.MX.sym(one.name_in(i), one.sparsity_in(i)) for i in range(one.n_in())]
        if n_dogs is None:  # each round's own 'before'
            args[one.index_in('before')] = ca.MX.sym('before', n_rows, iterations)
        fn = ca.Function(chain.name(), args, chain(*args))
        fn, self.compiled = maybe_compile(fn, compile)
        self._fn = BufferedFunction(fn)
        self._names = one.name_in()
        self._pending: tuple | None = None  # local rows whose polygon is not written yet

    def _set(self, name: str, value, rows: int | None = None, pad: float = 0.0) -> None:
        """Write an input by name; ``rows``: a per-coupled-row vector of that many rows,
        padded with ``pad`` to the padded size."""
        target = self._fn.inputs[self._names.index(name)]
        if rows is None:
            target[:] = value
        else:
            target[:] = pad
            target[:rows] = value

    def _rows(self, rows: TeamRows, C: np.ndarray) -> None:
        """Coupled rows' columns C (unpadded), b and price; padded rows hold 0 <= 1."""
        padded = np.zeros((self.R, C.shape[1]))
        padded[: len(rows.b)] = C
        self._set('coupled' if self.m else 'columns', padded.ravel(order='F'))
        self._set('b', rows.b, len(rows.b), pad=1.0)
        self._set('price', rows.price, len(rows.b))

    def _local(self, G: np.ndarray, h: np.ndarray, lead: tuple) -> None:
        """Local rows padded to L with rows 0 <= 1; their polygon waits for ``complete``
        (until then only the free optimum is tried: most ticks need no more)."""
        Gp, hp = np.zeros((*lead, self.L, 2)), np.ones((*lead, self.L))
        Gp[..., : G.shape[-2], :], hp[..., : h.shape[-1]] = G, h
        self._pending = (Gp, hp)
        slots = np.zeros((FIELDS, *hp.shape))
        slots[0], slots[1], slots[2], slots[5] = Gp[..., 0], Gp[..., 1], hp, 1.0  # no segment
        self._set('local', slots.reshape(FIELDS, -1).ravel(order='F'))
        self._set('empty', 0.0)

    def complete(self) -> bool:
        """Write the local rows' polygon (segments, corners, no point) if not yet done
        this tick; whether it was written now."""
        if self._pending is None:
            return False
        slots, empty = local_polygon(*self._pending)
        self._pending = None
        self._set('local', slots.ravel(order='F'))
        self._set('empty', empty.astype(float).reshape(-1))
        return True

    def load(self, rows: TeamRows) -> None:
        """Write one tick's rows of every dog into the inputs."""
        self._rows(rows, rows.coupled)
        self._set('grams', rows.grams().transpose(1, 0, 2).reshape(2, -1).ravel(order='F'))
        self._set('nominal', rows.nominal.reshape(-1))
        self._local(*rows.padded_local(), (self.m,))

    def load_own(self, rows: TeamRows, k: int, before: np.ndarray, view: np.ndarray) -> None:
        """Write dog k's rows and its teammates' contribution: from the proposals
        ``before`` (m, 2) in the first round's proposal, from ``view`` (m, 2, what it
        heard) everywhere else."""
        self._rows(rows, rows.columns(k))
        R = len(rows.b)
        held, old = view.copy(), before.copy()
        held[k] = old[k] = 0.0
        others = rows.coupled @ held.reshape(-1)
        self._set('others', others, R)
        first = np.zeros((self.K, self.R))  # (K, R): round by round, C-order = R x K 'F'
        first[:, :R] = others
        first[0, :R] = rows.coupled @ old.reshape(-1)
        self._set('before', first.reshape(-1))
        self._set('nominal', rows.nominal[k])
        self._set('n_dogs', rows.n_dogs)
        self._local(*rows.local[k], ())

    def hold(self) -> None:
        """Every round from now on proposes on the held view (after a tick's first)."""
        before = self._fn.inputs[self._names.index('before')].reshape(self.K, self.R)
        before[:] = self._fn.inputs[self._names.index('others')]

    def run(self, copy: SharingADMM, n_coupled: int, k: int | None = None):
        """From ``copy``'s state (dog k's proposal alone when k is given): every round's
        state (K, size) and [unresolved, stranded, primal, dual] (K, 4), the padding in."""
        R, n = self.R, self.n_u
        state = self._fn.inputs[0]
        state[:n] = copy.proposals.reshape(-1) if k is None else copy.proposals[k]
        state[n : n + 2 * R] = 0.0
        state[n : n + n_coupled] = copy.zbar
        state[n + R : n + R + n_coupled] = copy.w
        state[-2:] = copy.rho, copy.rounds
        states, diag = self._fn()
        return states.reshape(self.K, -1), diag.reshape(self.K, 4)

    def take(self, copy, state, diag, n_coupled: int, k: int | None = None) -> None:
        """Set ``copy`` to a round's ``state`` and its residuals from ``diag``."""
        R, n = self.R, self.n_u
        if k is None:
            copy.proposals[:] = state[:n].reshape(-1, 2)
        else:
            copy.proposals[k] = state[:n]
        copy.zbar = state[n : n + n_coupled].copy()
        copy.w = state[n + R : n + R + n_coupled].copy()
        copy.rho, copy.rounds = float(state[-2]), int(round(state[-1]))
        copy.residuals = (float(diag[2]), float(diag[3]))


def own_rounds(
    copy: SharingADMM,
    rows: TeamRows,
    iterations: int,
    view: np.ndarray,
    compile: str | bool = 'auto',
) -> tuple[int, bool]:
    """Up to ``iterations`` rounds of dog ``copy.k`` from a tick's first: it proposes on
    ``copy``'s proposals, then agrees, and proposes from then on, with its teammates'
    proposals as ``view`` (m, 2) holds them (what it heard before the tick).  Compiled,
    stopping before the first round whose local QP they leave to numpy.  (The rounds
    done, whether its local rows admitted no point.)"""
    k, n_coupled = copy.k, len(rows.b)
    chunk = min(iterations, CHUNK)
    fn = compiled_rounds(_padded(n_coupled), None, _padded(len(rows.local[k][1])), chunk, compile)
    fn.load_own(rows, k, copy.proposals, view)
    done, failed = 0, False
    while done < iterations:
        states, diag = fn.run(copy, n_coupled, k)
        left = min(iterations - done, chunk)
        free, stranded = _resolved(diag[:left], copy.relax)
        failed |= stranded
        if free:
            if done == 0:  # its first agreement: the teammates as heard
                copy.proposals[:] = view
                fn.hold()
            fn.take(copy, states[free - 1], diag[free - 1], n_coupled, k)
            done += free
        if free < left and not fn.complete():
            break
    return done, failed


def _resolved(diag: np.ndarray, relax: float | None) -> tuple[int, bool]:
    """How many of a call's rounds to take (those before the first whose local QP is
    numpy's: unresolved, or with no point where the dog relaxes its rows instead of
    stopping) and whether a dog of those rounds had no point (it stopped)."""
    numpy = (diag[:, 0] > 0.5) | ((diag[:, 1] > 0.5) & (relax is not None))
    free = int(numpy.argmax()) if numpy.any() else len(diag)
    return free, _stranded(diag[:free])


def _stranded(diag: np.ndarray) -> bool:
    """Whether a dog had no point in one of these rounds."""
    return bool((diag[:, 1] > 0.5).any())


def shared_rounds(
    copy: SharingADMM,
    rows: TeamRows,
    iterations: int,
    tolerance: float = 0.0,
    compile: str | bool = 'auto',
) -> tuple[np.ndarray, bool]:
    """``iterations`` rounds of one copy that every dog follows (a perfect network);
    stops early once both residuals are below ``tolerance``.  (proposals (m, 2),
    whether a dog's local rows admitted no point.)

    Compiled rounds up to one whose local QPs they leave to numpy; that round in numpy,
    then compiled again, until a call takes none of its rounds (the rest of the tick in
    numpy)."""
    n_coupled, m = len(rows.b), rows.n_dogs
    n_local = rows.padded_local()[1].shape[1]
    chunk = min(iterations, CHUNK)
    fn = compiled_rounds(_padded(n_coupled), m, _padded(n_local), chunk, compile)
    fn.load(rows)
    done, failed, compiled = 0, False, True
    while done < iterations:
        if compiled:
            states, diag = fn.run(copy, n_coupled)
            left = min(iterations - done, chunk)
            free, _ = _resolved(diag[:left], copy.relax)
            stopped = np.flatnonzero(np.maximum(diag[:free, 2], diag[:free, 3]) < tolerance)
            if len(stopped):
                free = int(stopped[0]) + 1
            failed |= _stranded(diag[:free])
            if free:
                fn.take(copy, states[free - 1], diag[free - 1], n_coupled)
                done += free
            if len(stopped):
                break
            if free == left or fn.complete():
                continue
            compiled = free > 0
        own, stranded = copy.propose_all(rows)  # exactly, in numpy
        failed |= bool(stranded.any())
        copy.agree(rows, own)
        done += 1
        if max(copy.residuals) < tolerance:
            break
    return copy.proposals.copy(), failed
