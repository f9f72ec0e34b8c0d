"""The CBF quadratic program ``dog_control`` / ``dog_control_with_col`` on ProxSuite.

    min |u - u_nom|^2 + rho_q |s|^2 + rho_l sum(s)
    s.t. A_soft u - s <= b_soft,  A_hard u <= b_hard,  s >= 0,  -u_max <= u <= u_max

With u_nom = 0, no slack and no box this is exactly the paper's QP.  The ProxSuite
object is built once per problem size and warm-started every tick, with the
settings docs/results/performance.md explains (duality-gap check on, cold start after
any unsolved tick, iteration cap, status checked every time).

Only rows that can be active are handed to the solver.  If a candidate u_c (the
previous tick's answer) is feasible, the optimum lies within rho = sqrt(cost(u_c))
of u_nom, so a unit-norm row whose distance from u_nom exceeds rho cannot be
active at the optimum and is dropped: the answer is exactly the full QP's.  Most
ticks keep a handful of 110 or 2,100 rows, and a smaller dense QP factorises
much faster.  Solver objects are kept per row capacity (see ``_capacity``), padded
with inactive rows, so sizes stay fixed and warm starts stay valid.

Rows are scaled to unit norm before solving.  That leaves the feasible set
unchanged but makes slack and tolerances mean "metres per second", which is
what keeps the badly scaled rows of a dog close to a sheep (k_D / r^5) solvable.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from herding_ros.core.portable import proxsuite

INF = 1e20
#: Primal active-set steps tried before handing a tick to ProxSuite.
ACTIVE_SET_STEPS = 6
#: ProxSuite inner iterations per outer iteration (see _FixedQP).
MAX_INNER_ITERATIONS = 3
#: ... and on the retry of a problem that cannot be infeasible (ProxSuite's default): with
#: few inner iterations its infeasibility test can fire on a badly scaled soft-only QP.
PATIENT_INNER_ITERATIONS = 1500
#: Above this many candidate rows the QP is solved by constraint generation.
WORKING_SET_START = 48
#: Rows added per round of constraint generation (the worst violations).
GENERATION_STEP = 16
#: Rounds of constraint generation that drop inactive rows; after them the set only grows.
MAX_ROUNDS = 12
#: Largest working set (rows) generation hands to ProxSuite; beyond it the tick is unsolved.
MAX_WORKING_SET = 256
_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: 'solved',
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: 'max_iter',
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: 'infeasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: 'dual_infeasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: 'closest_feasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_NOT_RUN: 'not_run',
}


@dataclass
class _Rounds:
    """Book-keeping of one tick's constraint generation."""

    tol: float  # a row violated by more than this (m/s) is added
    iters: int = 0
    retried: bool = False
    previous: tuple | None = None


@dataclass
class QPOutcome:
    """What one QP solve returned: velocities u, slacks s, status and cost of the solve."""

    u: np.ndarray
    slack: np.ndarray
    status: str
    solver_called: bool
    iterations: int
    retried: bool


def _small_solve(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """gram^-1 rhs for the tiny working sets of the active-set steps (closed form to 3 x 3).

    Up to 3 x 3 the arithmetic is done on Python floats: numpy's per-call and
    per-scalar overhead costs more than the few multiplications here.
    """
    k = rhs.size
    if k > 3:
        try:
            mu = np.linalg.solve(gram, rhs)
        except np.linalg.LinAlgError:
            return None
        return mu if np.isfinite(mu).all() else None
    g, r = gram.tolist(), rhs.tolist()
    if k == 1:
        return np.array([r[0] / g[0][0]]) if g[0][0] > 1e-24 else None
    if k == 2:
        (a, b), (c, d) = g
        det = a * d - b * c
        if abs(det) <= 1e-12 * max(abs(a * d), 1e-300):
            return None
        return np.array([(d * r[0] - b * r[1]) / det, (a * r[1] - c * r[0]) / det])
    # Cramer's rule.
    (a, b, c), (d, e, f), (g_, h, i) = g
    co = (e * i - f * h, f * g_ - d * i, d * h - e * g_)
    det = a * co[0] + b * co[1] + c * co[2]
    if abs(det) <= 1e-12 * max(abs(a * e * i), 1e-300):
        return None
    r0, r1, r2 = r
    return (
        np.array(
            [
                co[0] * r0 + (c * h - b * i) * r1 + (b * f - c * e) * r2,
                co[1] * r0 + (a * i - c * g_) * r1 + (c * d - a * f) * r2,
                co[2] * r0 + (b * g_ - a * h) * r1 + (a * e - b * d) * r2,
            ]
        )
        / det
    )


def _worst_violation(excess: np.ndarray, b: np.ndarray) -> int | None:
    """Index of the row most violated beyond its tolerance 1e-9 (1 + |b_i|), or None.

    The per-row tolerances are only formed when some row exceeds the smallest
    one (1e-9): on most ticks one argmax settles it.
    """
    worst = int(excess.argmax())
    if excess[worst] <= 1e-9:
        return None
    excess = excess - 1e-9 * (1.0 + np.abs(b))
    worst = int(excess.argmax())
    return worst if excess[worst] > 0 else None


def _capacity(k: int) -> int:
    """Rows of the solver object that takes k rows: a power of two up to 32, then multiples of 8.

    Fixed sizes keep objects (and their warm starts) reusable, but padding rows are
    not free: ProxSuite took 1.5 ms on 80 rows padded to 128 and 0.7 ms unpadded.
    """
    return max(4, 1 << (k - 1).bit_length()) if k <= 32 else -(-k // 8) * 8


class _FixedQP:
    """One ProxSuite object for ``cap`` rows, built once, warm-started every call.

    With slack, each of the ``cap`` row slots owns one slack variable whose price
    is that of the row loaded into the slot (hard rows and padding: no column,
    so their slack is 0).  Slacks per slot rather than per soft row keep the QP
    at n_u + cap variables: with one per row, the relaxed QP of a 100 x 20
    problem (every row soft) had 2,200 variables and took ~10 s per solve.
    """

    def __init__(
        self, n_u: int, cap: int, slack: bool, u_max: float | None, eps_abs: float, max_iter: int
    ) -> None:
        n_s = cap if slack else 0
        self.n_u, self.cap, self.n = n_u, cap, n_u + n_s
        self.slack = slack
        self.H = np.diag(np.full(self.n, 2.0))
        self.g = np.zeros(self.n)
        self.C = np.zeros((cap, self.n))
        self.lower = np.full(cap, -INF)
        self.upper = np.full(cap, INF)
        bound = INF if u_max is None else float(u_max)
        self.use_box = u_max is not None or n_s > 0
        self.l_box = np.r_[np.full(n_u, -bound), np.zeros(n_s)]
        self.u_box = np.r_[np.full(n_u, bound), np.full(n_s, INF)]
        self.qp = proxsuite.proxqp.dense.QP(self.n, 0, cap, self.use_box)
        st = self.qp.settings
        st.eps_abs, st.eps_rel, st.max_iter = eps_abs, 0.0, max_iter
        # Inner (proximal) iterations per outer step.  The default 1,500 let a hopeless tick
        # (speed-capped dogs, flock already lost) run 100 x 1,500 steps, ~1 s; with a few the
        # solver still converges on ordinary ticks and reports infeasibility in milliseconds.
        st.max_iter_in = MAX_INNER_ITERATIONS
        st.check_duality_gap = True
        st.eps_duality_gap_abs, st.eps_duality_gap_rel = 1e-7, 1e-7
        st.verbose = False
        # Rows arrive with unit norm, so Ruiz equilibration buys nothing and costs a pass.
        self.precondition = False
        self.initialised = False
        self.cold_next = True

    def load(
        self, rows: np.ndarray, upper: np.ndarray, prices: np.ndarray, u_nom: np.ndarray
    ) -> None:
        """Put k <= cap rows in; the rest become inactive padding (0 <= +inf).

        ``prices[i]`` is the slack price of row i, 0 for a hard row (ignored
        without slack): the objective gains price (s^2 + s) for its slot's slack.
        """
        k = rows.shape[0]
        n_u = self.n_u
        self.C[:k, :n_u] = rows
        self.C[k:, :n_u] = 0.0
        self.upper[:k] = upper
        self.upper[k:] = INF
        if self.slack:
            slot = np.zeros(self.cap)
            slot[:k] = prices
            soft = slot > 0
            # Hard and empty slots: no column and price 1, so that slack is exactly 0.
            price = np.where(soft, slot, 1.0)
            self.C[:, n_u:] = 0.0
            self.C[:, n_u:][np.diag_indices(self.cap)] = np.where(soft, -1.0, 0.0)
            diag = np.arange(n_u, self.n)
            self.H[diag, diag] = 2.0 * price
            self.g[n_u:] = np.where(soft, slot, 0.0)
        self.g[:n_u] = -2.0 * u_nom

    def slacks(self, z: np.ndarray, k: int) -> np.ndarray:
        """The slacks of the first k slots in a solution z."""
        return z[self.n_u : self.n_u + k] if self.slack else np.zeros(k)

    def run(self, retry: bool, patient: bool = False) -> tuple[str, np.ndarray, int]:
        """Solve once; ``retry`` doubles the outer iterations, ``patient`` also gives
        the inner ones ProxSuite's default (a problem known to be feasible)."""
        qp, settings = self.qp, self.qp.settings
        settings.initial_guess = (
            proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            if self.cold_next
            else proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        )
        box = dict(l_box=self.l_box, u_box=self.u_box) if self.use_box else {}
        if not self.initialised:
            qp.init(
                self.H,
                self.g,
                None,
                None,
                self.C,
                self.lower,
                self.upper,
                compute_preconditioner=self.precondition,
                **box,
            )
            self.initialised = True
        else:
            qp.update(H=self.H if self.slack else None, g=self.g, C=self.C, u=self.upper, **box)
        saved = settings.max_iter, settings.max_iter_in
        if retry:
            settings.max_iter = 2 * saved[0]
        if patient:
            settings.max_iter_in = PATIENT_INNER_ITERATIONS
        try:
            qp.solve()
        finally:
            settings.max_iter, settings.max_iter_in = saved
        status = _STATUS.get(qp.results.info.status, 'failed')
        z = np.array(qp.results.x, copy=True)  # results.x is overwritten by the next solve
        if status == 'solved' and not np.all(np.isfinite(z)):
            status = 'failed'
        self.cold_next = status != 'solved'
        return status, z, int(qp.results.info.iter)

    def duals(self, k: int) -> np.ndarray:
        """Multipliers of the first k rows from the last solve (> 0: the upper bound binds)."""
        return np.array(self.qp.results.z[:k])


class _NormalisedRows:
    """Rows A u <= b scaled to unit norm, formed only for the subsets the solver needs.

    At 2,100 rows, scaling the whole matrix every tick costs more than the QP on
    the few rows that matter.
    """

    def __init__(self, A: np.ndarray, scale: np.ndarray, bn: np.ndarray) -> None:
        self.A, self.scale, self.bn = A, scale, bn

    def matrix(self, idx: np.ndarray) -> np.ndarray:
        return self.A[idx] * self.scale[idx, None]

    def excess(self, idx: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(a_i u - b_i) / |a_i| for rows idx: > 0 means violated."""
        return (self.A[idx] @ u) * self.scale[idx] - self.bn[idx]

    def excess_all(self, u: np.ndarray) -> np.ndarray:
        """(a_i u - b_i) / |a_i| for every row (trivial rows, b = INF: about -1e20)."""
        return (self.A @ u) * self.scale - self.bn


class BarrierQP:
    """A min-norm QP over stacked dog velocities with optional slack and box, screened rows.

    ``soft`` marks rows that may be relaxed when ``slack_penalty`` is set; hard
    rows (collision) are never relaxed.  ``u_max`` bounds every velocity component.
    ``screen=False`` always hands every row to the solver (for comparison).
    """

    def __init__(
        self,
        n_u: int,
        soft: np.ndarray,
        slack_penalty: float | None = None,
        u_max: float | None = None,
        eps_abs: float = 1e-7,
        max_iter: int = 100,
        screen: bool = True,
    ) -> None:
        self.soft = np.asarray(soft, dtype=bool)
        self.n_u, self.n_rows = n_u, self.soft.size
        # Per-row slack prices (0 on hard rows): a scalar, or one value per row.
        self._row_penalty = np.zeros(self.n_rows)
        self.penalty: np.ndarray | None = None
        if slack_penalty is not None and np.any(np.asarray(slack_penalty) > 0):
            self._row_penalty[:] = np.broadcast_to(np.asarray(slack_penalty, float), self.n_rows)
            self._row_penalty[~self.soft] = 0.0
            self.penalty = self._row_penalty[self.soft].copy()
            if not np.all(self.penalty > 0):
                raise ValueError('slack_penalty must be > 0 on every soft row')
        self.u_max = u_max
        self.screen = screen
        self._args = (eps_abs, max_iter)
        self._objects: dict[int, _FixedQP] = {}
        self._last_u: np.ndarray | None = None
        self._zero = np.zeros(n_u)
        # Index of each soft row among the soft rows (its entry of QPOutcome.slack); -1: hard.
        self._slack_col = np.full(self.n_rows, -1)
        if self.penalty is not None:
            self._slack_col[self.soft] = np.arange(int(self.soft.sum()))
        self._last_active: set[int] = set()
        self._scale = np.ones(self.n_rows)

    def reset(self) -> None:
        """Forget everything a solve leaves behind: the warm start, the screening
        candidate and the solver objects themselves.

        Dropping the objects (rebuilt at the next solve, microseconds) rather than
        flagging them cold means nothing a solve leaves inside ProxSuite can reach
        the next run: a study's row is the same whichever runs a worker did before.
        """
        self._last_u = None
        self._last_active = set()
        self._objects.clear()

    def _object(self, k: int) -> _FixedQP:
        cap = self.n_rows if not self.screen else min(self.n_rows, _capacity(k))
        if cap not in self._objects:
            self._objects[cap] = _FixedQP(
                self.n_u, cap, self.penalty is not None, self.u_max, *self._args
            )
        return self._objects[cap]

    def _radius(self, rows: '_NormalisedRows', u_nom: np.ndarray) -> float:
        """An upper bound on |u* - u_nom| from the previous answer, or inf."""
        if not self.screen or self._last_u is None:
            return np.inf
        u_c = self._last_u if self.u_max is None else np.clip(self._last_u, -self.u_max, self.u_max)
        viol = rows.excess_all(u_c)
        if np.any(viol[~self.soft] > 0) or (self.penalty is None and np.any(viol > 0)):
            return np.inf
        cost = float((u_c - u_nom) @ (u_c - u_nom))
        if self.penalty is not None:
            s = np.maximum(viol[self.soft], 0.0)
            cost += float(self.penalty @ (s * s + s))
        return np.sqrt(cost)

    def _active_set_guess(self, A, b, r, u_nom) -> np.ndarray | None:
        """The optimum by a few primal active-set steps, certified by KKT, else None.

        ``r = b - A u_nom``.  Starting from the rows violated at u_nom plus last
        tick's active rows, project u_nom onto the working set (equality-
        constrained least distance), drop a row with a negative multiplier or add
        the most violated row, at most ``ACTIVE_SET_STEPS`` times.  A result is
        returned only when the KKT conditions certify it (multipliers >= 0 and
        below the slack's linear price on soft rows, every row satisfied, u
        strictly inside the box): then it is the QP's unique optimum, found in
        microseconds.  Otherwise ProxSuite solves the tick.
        """
        # Last tick's active rows alone, when there are any: the flock moves little in one
        # tick, so they are usually this tick's active set too (docs/results/performance.md),
        # while rows violated at u_nom are often
        # satisfied once the active ones hold.  Missing rows are added one per step.
        work = (
            sorted(self._last_active) if self._last_active else (r < 0).nonzero()[0].tolist()
        )  # methods: numpy's wrappers cost here
        for _ in range(ACTIVE_SET_STEPS):
            if not work or len(work) > min(self.n_u, 6):
                return None
            As = A[work]
            mu = _small_solve(As @ As.T, -r[work])
            if mu is None:
                return None
            if mu.min() < 0:
                work.pop(int(mu.argmin()))
                continue
            u = u_nom - As.T @ mu
            worst = _worst_violation(A @ u - b, b)
            if worst is not None:
                work = sorted(set(work) | {worst})
                continue
            if self.penalty is not None:
                # The multiplier of the unit-norm row is 2 mu |a|; the slack's price is penalty.
                soft = self.soft[work]
                if soft.any() and np.any(
                    2.0 * mu[soft] * np.linalg.norm(As[soft], axis=1)
                    > self._row_penalty[work][soft]
                ):
                    return None
            if self.u_max is not None and np.abs(u).max() >= self.u_max:
                return None
            self._last_active = set(work)
            return u
        return None

    def _run(self, rows: '_NormalisedRows', keep, u_nom) -> tuple[str, np.ndarray, int, bool]:
        """Solve with rows ``keep`` only; a failed warm start is retried cold."""
        obj = self._object(keep.size)
        obj.load(rows.matrix(keep), rows.bn[keep], self._row_penalty[keep], u_nom)
        warm = not obj.cold_next
        status, z, iters = obj.run(retry=False)
        retried = False
        # With only soft rows (each with its slack) and a box around 0 no subset can be
        # infeasible, whatever the solver says after its few inner iterations.
        feasible = status != 'solved' and self.penalty is not None and bool(self.soft[keep].all())
        if status != 'solved' and (warm or status == 'max_iter' or feasible):
            # A warm start carried over from a hard tick can stall or even report a feasible
            # problem infeasible: once more, cold, with more iterations.
            obj.cold_next = True
            status, z, iters = obj.run(retry=True, patient=feasible)
            retried = True
        return status, z, iters, retried

    def _generate(self, rows: '_NormalisedRows', margin, keep, u_nom):
        """Constraint generation: solve on a working set, add the rows it violates, repeat.

        A hard tick can leave thousands of candidate rows (the previous answer is
        infeasible, so nothing can be screened out) while a few dozen are active.
        The QP on a subset of the rows is a relaxation, so once its answer
        satisfies every candidate row it is the full QP's optimum, exactly.  The
        working set starts from the most violated rows at u_nom and last tick's
        active rows; each round keeps only the rows the subset's answer holds
        active and adds the ``GENERATION_STEP`` worst violations.  Keeping the
        active rows keeps the relaxation's optimum, so its cost never decreases
        and the rounds cannot undo each other; dropping the others keeps every
        subset small (ProxSuite's time per iteration grows with the row count;
        docs/results/performance.md).

        After ``MAX_ROUNDS`` the set only grows (twice the step per round), and
        the whole candidate set is solved at once only if it has at most
        ``MAX_WORKING_SET`` rows.  A working set that would outgrow that limit
        ends the tick unsolved (status ``'max_rounds'``) rather than hand
        ProxSuite a dense QP of thousands of rows (with slack, as many
        variables, which takes minutes).
        Soft rows need this: every row with a positive slack at the optimum must
        be in the set, so the set can need dozens of rounds.
        """
        step = GENERATION_STEP
        order = keep[np.argsort(margin[keep])]
        last = [i for i in sorted(self._last_active) if margin[i] <= margin[order[-1]]]
        work = list(dict.fromkeys([*order[:step].tolist(), *last]))
        rounds = _Rounds(tol=10.0 * self._args[0])
        for round_ in itertools.count():
            subset = np.array(work)
            if round_ >= MAX_ROUNDS and keep.size <= MAX_WORKING_SET:
                subset = keep  # small enough: all at once
            status, z, excess, bad = self._round(rows, keep, subset, u_nom, rounds)
            if status != 'solved' or not bad.size:
                # Infeasible hard rows on a subset are infeasible on the whole, and a subset
                # the solver cannot settle will not be easier with more rows.
                return status, z, rounds.iters, rounds.retried, subset
            worst = bad[np.argsort(-excess[bad])]
            if round_ + 1 < MAX_ROUNDS:
                duals = self._object(subset.size).duals(subset.size)
                held = subset[(excess[subset] > -rounds.tol) | (duals > 0)]
                work = [*held.tolist(), *worst[:step].tolist()]
            else:
                work = [*subset.tolist(), *worst[: 2 * step].tolist()]
            if len(work) > MAX_WORKING_SET:
                return 'max_rounds', z, rounds.iters, rounds.retried, subset

    def _round(self, rows: '_NormalisedRows', keep, subset, u_nom, rounds: _Rounds):
        """One generation round on ``subset``: (status, z, excess of every row, violated rows)."""
        obj = self._object(subset.size)
        # Within one solver object the previous round's duals belong to the same rows
        # only if that round's rows are a prefix of this one's: then warm, else cold.
        if (
            rounds.previous is None
            or rounds.previous[0] is not obj
            or not np.array_equal(subset[: rounds.previous[1].size], rounds.previous[1])
        ):
            obj.cold_next = True
        rounds.previous = (obj, subset)
        status, z, iters, retried = self._run(rows, subset, u_nom)
        rounds.iters += iters
        rounds.retried |= retried
        if status != 'solved':
            return status, z, None, np.zeros(0, dtype=int)
        excess = rows.excess_all(z[: self.n_u])  # one product beats gathering rows
        seen = np.zeros(self.n_rows, dtype=bool)
        seen[subset] = True
        rest = keep[~seen[keep]]  # the solver saw the others
        return status, z, excess, rest[excess[rest] > rounds.tol]

    def solve(self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None = None) -> QPOutcome:
        """Solve for u given rows A u <= b (A: rows x n_u) and an optional nominal u."""
        if u_nom is None:
            u_nom, r = self._zero, b
        else:
            u_nom = np.asarray(u_nom, dtype=float)
            if self.u_max is not None:
                u_nom = np.clip(u_nom, -self.u_max, self.u_max)
            r = b - A @ u_nom
        if self.n_rows == 0 or r.min() >= 0:
            # The nominal (zero for the paper's QP) already satisfies every row: it is optimal.
            self._last_u = u_nom
            self._last_active = set()
            return QPOutcome(u_nom.copy(), np.zeros(0), 'solved', False, 0, False)
        shortcut = self._active_set_guess(A, b, r, u_nom)
        if shortcut is not None:
            self._last_u = shortcut
            return QPOutcome(shortcut, np.zeros(0), 'solved', False, 0, False)
        norms = np.sqrt(np.einsum('ij,ij->i', A, A))
        active = norms > 1e-12
        scale = 1.0 / np.where(active, norms, 1.0)
        bn, margin = b * scale, r * scale
        # A zero row is 0 <= b: always true, or impossible unless it has a slack.
        trivial = ~active & (b >= 0)
        bn[trivial] = INF
        margin[trivial] = INF
        self._scale = scale
        rows = _NormalisedRows(A, scale, bn)
        keep = np.flatnonzero(margin <= self._radius(rows, u_nom) * (1 + 1e-9) + 1e-12)
        if self.screen and keep.size > WORKING_SET_START:
            status, z, iters, retried, keep = self._generate(rows, margin, keep, u_nom)
        else:
            status, z, iters, retried = self._run(rows, keep, u_nom)
        u = z[: self.n_u]
        slack = np.zeros(0)
        if self.penalty is not None:  # per soft row, 0 for rows the solver did not see
            slack = np.zeros(self.penalty.size)
            cols = self._slack_col[keep]
            loaded = cols >= 0
            slack[cols[loaded]] = self._object(keep.size).slacks(z, keep.size)[loaded]
        self._last_u = u.copy() if status == 'solved' else None
        self._last_active = set()
        if status == 'solved':
            rows_active = np.abs(rows.excess(keep, u)) <= 1e-6
            self._last_active = set(keep[rows_active].tolist())
        return QPOutcome(u, slack, status, True, iters, retried)

    def max_violation(self, A: np.ndarray, b: np.ndarray, u: np.ndarray) -> float:
        """Largest violation of a hard row (every row without slack) by u, in m/s."""
        if self.n_rows == 0:
            return 0.0
        viol = (A @ u - b) * self._scale
        if self.penalty is not None:
            viol[self.soft] = -np.inf
        return float(max(viol.max(initial=-np.inf), 0.0))
