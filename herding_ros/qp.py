"""The CBF quadratic program ``dog_control`` / ``dog_control_with_col`` on ProxSuite.

    min |u - u_nom|^2 + rho_q |s|^2 + rho_l sum(s)
    s.t. A_soft u - s <= b_soft,  A_hard u <= b_hard,  s >= 0,  -u_max <= u <= u_max

With u_nom = 0, no slack and no box this is exactly the paper's QP.  The ProxSuite
object is built once per problem size and warm-started every tick; the facts
behind the settings are in shared/REFERENCES.md (duality-gap check on, cold
start after any unsolved tick, iteration cap, status checked every time).

Rows are scaled to unit norm before solving.  That leaves the feasible set
unchanged but makes slack and tolerances mean "metres per second", which is
what keeps the badly scaled rows of a dog close to a sheep (k_D / r^5) solvable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

INF = 1e20
_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: 'solved',
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: 'max_iter',
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: 'infeasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: 'dual_infeasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: 'closest_feasible',
    proxsuite.proxqp.QPSolverOutput.PROXQP_NOT_RUN: 'not_run',
}


@dataclass
class QPOutcome:
    """What one QP solve returned: velocities u, slacks s, status and cost of the solve."""

    u: np.ndarray
    slack: np.ndarray
    status: str
    solver_called: bool
    iterations: int
    retried: bool


class BarrierQP:
    """A fixed-size min-norm QP over stacked dog velocities with optional slack and box.

    ``soft`` marks rows that may be relaxed when ``slack_penalty`` is set; hard
    rows (collision) are never relaxed.  ``u_max`` bounds every velocity component.
    """

    def __init__(self, n_u: int, soft: np.ndarray, slack_penalty: float | None = None,
                 u_max: float | None = None, eps_abs: float = 1e-7, max_iter: int = 200) -> None:
        soft = np.asarray(soft, dtype=bool)
        self.n_u, self.n_rows = n_u, soft.size
        self.soft_rows = np.flatnonzero(soft) if slack_penalty else np.zeros(0, dtype=int)
        n_s = self.soft_rows.size
        self.n = n_u + n_s
        self.u_max = u_max
        self.use_box = u_max is not None or n_s > 0
        penalty = float(slack_penalty or 0.0)
        self.H = np.diag(np.r_[np.full(n_u, 2.0), np.full(n_s, 2.0 * penalty)])
        self.g = np.r_[np.zeros(n_u), np.full(n_s, penalty)]
        self.C = np.zeros((self.n_rows, self.n))
        self.C[self.soft_rows, n_u + np.arange(n_s)] = -1.0
        self.lower = np.full(self.n_rows, -INF)
        self.upper = np.zeros(self.n_rows)
        bound = INF if u_max is None else float(u_max)
        self.l_box = np.r_[np.full(n_u, -bound), np.zeros(n_s)]
        self.u_box = np.r_[np.full(n_u, bound), np.full(n_s, INF)]
        self._qp = proxsuite.proxqp.dense.QP(self.n, 0, self.n_rows, self.use_box)
        s = self._qp.settings
        s.eps_abs, s.eps_rel, s.max_iter = eps_abs, 0.0, max_iter
        s.check_duality_gap = True
        s.eps_duality_gap_abs, s.eps_duality_gap_rel = 1e-7, 1e-7
        s.verbose = False
        self._initialised = False
        self._cold_next = True

    def solve(self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None = None) -> QPOutcome:
        """Solve for u given rows A u <= b (A: rows x n_u) and an optional nominal u."""
        u_nom = np.zeros(self.n_u) if u_nom is None else np.asarray(u_nom, dtype=float)
        if self.u_max is not None:
            u_nom = np.clip(u_nom, -self.u_max, self.u_max)
        if self.n_rows == 0 or np.all(A @ u_nom <= b):
            # The nominal (zero for the paper's QP) already satisfies every row: it is optimal.
            return QPOutcome(u_nom.copy(), np.zeros(self.soft_rows.size), 'solved', False, 0, False)
        norms = np.sqrt(np.einsum('ij,ij->i', A, A))
        active = norms > 1e-12
        scale = np.where(active, 1.0 / np.where(active, norms, 1.0), 1.0)
        self.C[:, :self.n_u] = A * scale[:, None]
        self.upper[:] = b * scale
        # A zero row is 0 <= b: always true, or impossible unless it has a slack.
        trivially_true = ~active & (b >= 0)
        self.upper[trivially_true] = INF
        self.g[:self.n_u] = -2.0 * u_nom
        outcome = self._run(retry=False)
        if outcome.status != 'solved':
            self._cold_next = True
            outcome = self._run(retry=True)
        return outcome

    def _run(self, retry: bool) -> QPOutcome:
        qp, settings = self._qp, self._qp.settings
        settings.initial_guess = (
            proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS if self._cold_next
            else proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
        box = dict(l_box=self.l_box, u_box=self.u_box) if self.use_box else {}
        if not self._initialised:
            qp.init(self.H, self.g, None, None, self.C, self.lower, self.upper, **box)
            self._initialised = True
        else:
            qp.update(g=self.g, C=self.C, u=self.upper, **box)
        if retry:
            settings.max_iter *= 2
        try:
            qp.solve()
        finally:
            if retry:
                settings.max_iter //= 2
        status = _STATUS.get(qp.results.info.status, 'failed')
        z = np.array(qp.results.x, copy=True)     # results.x is overwritten by the next solve
        if status == 'solved' and not np.all(np.isfinite(z)):
            status = 'failed'
        self._cold_next = status != 'solved'
        return QPOutcome(z[:self.n_u], z[self.n_u:], status, True,
                         int(qp.results.info.iter), retry)

