"""The sheep's flocking dynamics, label ``sheepdynamics`` in the paper.

    f_i = k_S sum_{j != i} (1 - R_S^3 / |x_Sj - x_Si|^3) (x_Sj - x_Si)
        + k_G (x_G - x_Si)
        + k_D sum_k (x_Si - x_Dk) / |x_Si - x_Dk|^3

The same model is evaluated two ways: vectorised numpy for simulation (hot path,
millions of calls in a Monte Carlo study) and a CasADi expression from which the
barrier rows are derived by automatic differentiation.  ``test_model.py`` checks
that the two agree to round-off, so there is one model with two evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from herding_ros.core.validation import check_nonnegative, check_points, check_positive

#: Distances below this are treated as coincident agents.  The model has a
#: 1/r^3 singularity there, so we refuse rather than return inf or NaN.
COINCIDENT_DISTANCE = 1e-9


class CoincidentAgentsError(ValueError):
    """Two agents share a position, where the sheep model is singular."""


@dataclass(frozen=True)
class SheepModel:
    """Gains and goal of the sheep's flocking dynamics.

    Parameters follow the paper: ``k_s`` cohesion, ``k_g`` goal attraction,
    ``k_d`` dog repulsion, ``r_s`` the sheep's safety radius (cohesion turns to
    repulsion below it), ``goal`` the common goal x_G.
    """

    k_s: float = 0.3
    k_g: float = 1.0
    k_d: float = 0.08
    r_s: float = 0.15
    goal: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        check_nonnegative('k_s', self.k_s)
        check_nonnegative('k_g', self.k_g)
        check_nonnegative('k_d', self.k_d)
        check_positive('r_s', self.r_s)
        goal = tuple(float(g) for g in np.asarray(self.goal, dtype=float).ravel())
        if len(goal) != 2 or not all(np.isfinite(goal)):
            raise ValueError(f'goal must be two finite numbers [x, y], got {self.goal!r}')
        object.__setattr__(self, 'goal', goal)

    # -- numeric -----------------------------------------------------------------
    def velocity(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> np.ndarray:
        """Sheep velocities (n, 2) for sheep positions (n, 2) and dog positions (m, 2).

        Raises CoincidentAgentsError when two sheep, or a sheep and a dog, coincide.
        """
        xs = check_points('sheep_xy', sheep_xy)
        xd = check_points('dog_xy', dog_xy, allow_empty=True)
        return self._velocity(xs, xd)

    def _velocity(self, xs: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Velocity without input validation, for the simulator's inner loop."""
        n = xs.shape[0]
        d_ss = xs[None, :, :] - xs[:, None, :]  # [i, j] = x_j - x_i
        r_ss = np.sqrt(np.einsum('ijk,ijk->ij', d_ss, d_ss))
        np.fill_diagonal(r_ss, np.inf)
        if n > 1 and r_ss.min() < COINCIDENT_DISTANCE:
            i, j = np.unravel_index(np.argmin(r_ss), r_ss.shape)
            raise CoincidentAgentsError(f'sheep {i} and sheep {j} coincide at {xs[i].tolist()}')
        coh = (1.0 - self.r_s**3 / r_ss**3)[:, :, None] * d_ss
        coh[np.arange(n), np.arange(n)] = 0.0
        v = self.k_s * coh.sum(axis=1) + self.k_g * (np.asarray(self.goal) - xs)
        if xd.shape[0]:
            d_sd = xs[:, None, :] - xd[None, :, :]  # [i, k] = x_Si - x_Dk
            r_sd = np.sqrt(np.einsum('ijk,ijk->ij', d_sd, d_sd))
            if r_sd.min() < COINCIDENT_DISTANCE:
                i, k = np.unravel_index(np.argmin(r_sd), r_sd.shape)
                raise CoincidentAgentsError(f'sheep {i} and dog {k} coincide at {xs[i].tolist()}')
            v += self.k_d * (d_sd / r_sd[:, :, None] ** 3).sum(axis=1)
        return v

    # -- symbolic ----------------------------------------------------------------
    def symbolic_velocity(
        self, xs: ca.SX, xd: ca.SX, gains: Sequence[ca.SX] | None = None
    ) -> ca.SX:
        """The same model as a CasADi expression.

        ``xs`` is an (n, 2) SX, ``xd`` an (m, 2) SX; returns (n, 2).  ``gains``
        optionally replaces (k_s, k_g, k_d, r_s, goal_x, goal_y) by symbols, so a
        compiled controller can change them without being rebuilt.
        """
        k_s, k_g, k_d, r_s, gx, gy = (
            gains
            if gains is not None
            else (self.k_s, self.k_g, self.k_d, self.r_s, self.goal[0], self.goal[1])
        )
        n, m = xs.shape[0], xd.shape[0]
        # Each sheep pair's 1/r^3 is formed once and used by both sheep; r^3 = r^2 sqrt(r^2)
        # avoids pow(), which dominates the generated code otherwise.
        inv_r3 = {}
        for i in range(n):
            for j in range(i + 1, n):
                d = xs[j, :] - xs[i, :]
                r2 = ca.dot(d, d)
                inv_r3[i, j] = inv_r3[j, i] = 1.0 / (r2 * ca.sqrt(r2))
        rows = []
        for i in range(n):
            fi = k_g * (ca.horzcat(gx, gy) - xs[i, :])
            for j in range(n):
                if j != i:
                    fi = fi + k_s * (1 - r_s**3 * inv_r3[i, j]) * (xs[j, :] - xs[i, :])
            for k in range(m):
                d = xs[i, :] - xd[k, :]
                r2 = ca.dot(d, d)
                fi = fi + k_d * d / (r2 * ca.sqrt(r2))
            rows.append(fi)
        return ca.vertcat(*rows)

    def gain_vector(self) -> np.ndarray:
        """(k_s, k_g, k_d, r_s, goal_x, goal_y): the numbers behind ``gains`` above."""
        return np.array([self.k_s, self.k_g, self.k_d, self.r_s, *self.goal])
