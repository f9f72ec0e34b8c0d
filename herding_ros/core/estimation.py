"""Learn the sheep's dynamics from their observed motion: a recursive least-squares estimator.

``sheepdynamics`` is linear in the parameter vector

    theta = (k_S, k_S R_S^3, k_G, k_G x_G, k_G y_G, k_D)

because f_i = k_S sum_j d_ij - (k_S R_S^3) sum_j d_ij / |d_ij|^3 - k_G x_i + k_G x_G
+ k_D sum_k e_ik / |e_ik|^3, with d_ij = x_j - x_i and e_ik = x_i - x_Dk.  So each
sheep's velocity is y_i = Phi_i theta with a 2 x 6 regressor Phi_i built from the
positions alone, and theta follows from least squares.

Velocities come from the poses by a local quadratic fit (a Savitzky-Golay filter on
irregular time stamps) over the last ``frames`` samples, evaluated at the window's
centre, where the regressor uses the fit's smoothed positions: with 2 mm noise at
100 Hz and the default 11 frames (0.1 s) the velocity error is about 19 mm/s per axis.
A longer window is quieter but worse: a flock's motion is not quadratic over 0.2 s, and
the fit's bias, which least squares does not average out, then dominates (measured in
docs/results/estimation.md).

The normal equations are accumulated with a forgetting factor and a Gaussian prior
(the nominal model, with ``prior_std`` relative spread), so a parameter the data do
not determine (k_D while the dogs are far and still) stays at the prior, and the
posterior covariance says how well each one is known.  ``excited`` reports, per
parameter, whether the data have shrunk its prior variance tenfold.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.model import SheepModel

PARAMETERS = ('k_s', 'k_s_r_s3', 'k_g', 'k_g_goal_x', 'k_g_goal_y', 'k_d')

#: Frames of the velocity fit (odd, at least 5): 0.1 s at 100 Hz (see the module docstring).
FRAMES = 11
#: With ``max_speed``, a sheep seen faster than this fraction of it is taken as running at
#: its cap: its velocity is then the cap along the model's direction, not Phi theta.  0.8
#: leaves 3 standard deviations of the fit's velocity noise (2 mm, 100 Hz) below a 0.3 m/s cap.
SATURATED = 0.8


def theta_of(model: SheepModel) -> np.ndarray:
    """The linear parameter vector of a model."""
    gx, gy = model.goal
    return np.array(
        [model.k_s, model.k_s * model.r_s**3, model.k_g, model.k_g * gx, model.k_g * gy, model.k_d]
    )


def model_of(theta: np.ndarray, fallback: SheepModel) -> SheepModel:
    """A SheepModel from theta; ``fallback``'s value where theta cannot give one."""
    k_s, ksr3, k_g, kgx, kgy, k_d = (float(v) for v in theta)
    r_s = (ksr3 / k_s) ** (1.0 / 3.0) if k_s > 1e-9 and ksr3 > 0 else fallback.r_s
    goal = (kgx / k_g, kgy / k_g) if k_g > 1e-9 else fallback.goal
    return SheepModel(k_s=max(k_s, 0.0), k_g=max(k_g, 0.0), k_d=max(k_d, 0.0), r_s=r_s, goal=goal)


def symbolic_regressor(xs: ca.SX, xd: ca.SX) -> ca.SX:
    """(2n, 6) regressor of (n, 2) sheep and (m, 2) dog positions, rows x_1, y_1, x_2, ...:
    the stacked sheep velocities are regressor @ theta (a test checks it against the model)."""
    n, m = xs.shape[0], xd.shape[0]
    rows = []
    for i in range(n):
        attract, repel, flee = ca.SX.zeros(1, 2), ca.SX.zeros(1, 2), ca.SX.zeros(1, 2)
        for j in range(n):
            if j != i:
                d = xs[j, :] - xs[i, :]
                r2 = ca.dot(d, d)
                attract += d
                repel -= d / (r2 * ca.sqrt(r2))
        for k in range(m):
            e = xs[i, :] - xd[k, :]
            e2 = ca.dot(e, e)
            flee += e / (e2 * ca.sqrt(e2))
        for axis in range(2):
            rows.append(
                ca.horzcat(
                    attract[axis],
                    repel[axis],
                    -xs[i, axis],
                    float(axis == 0),
                    float(axis == 1),
                    flee[axis],
                )
            )
    return ca.vertcat(*rows)


@functools.lru_cache(maxsize=None)
def regressor_function(n_sheep: int, n_dogs: int, compile: str | bool = 'auto') -> ca.Function:
    """(sheep, dogs, velocities) -> (phi^T phi, phi^T v, phi, sum of phi) for one size,
    built (and compiled, when worthwhile) once per process: generated C makes an
    estimator update a few microseconds where numpy's small-array calls took tens."""
    xs, xd, v = (
        ca.SX.sym(name, 2 * count)
        for name, count in (('xs', n_sheep), ('xd', n_dogs), ('v', n_sheep))
    )
    phi = symbolic_regressor(ca.reshape(xs, 2, n_sheep).T, ca.reshape(xd, 2, n_dogs).T)
    fn = ca.Function(
        'sheep_regressor',
        [xs, xd, v],
        [ca.densify(phi.T @ phi), ca.densify(phi.T @ v), ca.densify(phi), ca.sum1(ca.sum2(phi))],
    )
    return maybe_compile(fn, compile)[0]


class Regressor:
    """The regressor of one problem size, evaluated into owned buffers (no allocation)."""

    def __init__(self, n_sheep: int, n_dogs: int, compile: str | bool = 'auto') -> None:
        self.n, self.m = n_sheep, n_dogs
        self._fn = BufferedFunction(regressor_function(n_sheep, n_dogs, compile))

    def __call__(self, xs: np.ndarray, xd: np.ndarray, velocity: np.ndarray | None = None):
        """(phi^T phi (6, 6), phi^T v (6,), phi (2n, 6), finite?), arrays overwritten by the
        next call; phi^T v is zero without ``velocity``."""
        inputs = self._fn.inputs
        inputs[0][:] = np.ravel(xs)
        inputs[1][:] = np.ravel(xd)
        inputs[2][:] = 0.0 if velocity is None else np.ravel(velocity)
        info, rhs, phi, total = self._fn()
        return (info.reshape(6, 6), rhs, phi.reshape(6, 2 * self.n).T, bool(np.isfinite(total[0])))


def regressor(xs: np.ndarray, xd: np.ndarray) -> np.ndarray:
    """(2n, 6) regressor: the stacked sheep velocities are regressor @ theta."""
    xs = np.asarray(xs, dtype=float).reshape(-1, 2)
    xd = np.asarray(xd, dtype=float).reshape(-1, 2)
    return Regressor(len(xs), len(xd))(xs, xd)[2].copy()


@dataclass
class Excitation:
    """Per parameter: the posterior variance as a fraction of the prior's, and whether the
    data determine it (fraction below ``threshold``)."""

    fraction: np.ndarray
    threshold: float = 0.1

    @property
    def determined(self) -> dict[str, bool]:
        return {name: bool(f < self.threshold) for name, f in zip(PARAMETERS, self.fraction)}


class SheepModelEstimator:
    """Recursive least squares for the sheep's gains, safety radius and goal (see module)."""

    def __init__(
        self,
        n_sheep: int,
        n_dogs: int,
        prior: SheepModel | None = None,
        prior_std: float = 0.5,
        frames: int = FRAMES,
        forgetting: float = 1.0,
        noise_std: float = 0.01,
        max_speed: float | None = None,
    ) -> None:
        if int(n_sheep) != n_sheep or n_sheep < 1:
            raise ValueError(f'n_sheep must be a positive integer, got {n_sheep!r}')
        if int(n_dogs) != n_dogs or n_dogs < 0:
            raise ValueError(f'n_dogs must be a non-negative integer, got {n_dogs!r}')
        if int(frames) != frames or frames < 5 or frames % 2 == 0:
            raise ValueError(f'frames must be an odd integer >= 5, got {frames!r}')
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f'forgetting must be in (0, 1], got {forgetting!r}')
        if not (prior_std > 0 and noise_std > 0):
            raise ValueError('prior_std and noise_std must be > 0')
        if max_speed is not None and not (np.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f'max_speed must be > 0 m/s or None, got {max_speed!r}')
        # Sheep robots capped at this speed (None: sheep that follow the model's speed).
        self.max_speed = None if max_speed is None else float(max_speed)
        self.saturated = 0  # sheep-frames left out at the cap
        self.n, self.m = int(n_sheep), int(n_dogs)
        self.prior = prior if prior is not None else SheepModel()
        self.frames, self.forgetting, self.noise_std = int(frames), float(forgetting), noise_std
        theta0 = theta_of(self.prior)
        # Prior spread relative to each value (goal terms relative to k_G times 1 m).
        scale = np.maximum(np.abs(theta0), [1e-2, 1e-5, 1e-2, self.prior.k_g, self.prior.k_g, 1e-3])
        self._prior_info = np.diag(1.0 / (prior_std * scale) ** 2) * noise_std**2
        self._theta0 = theta0
        self._info = np.zeros((6, 6))
        self._rhs = np.zeros(6)
        # Ring buffers of the last ``frames`` frames (oldest at ``_head`` once full).
        self._times = np.zeros(self.frames)
        self._pos = np.zeros((self.frames, 2 * self.n))
        self._dogs = np.zeros((self.frames, 2 * self.m))
        self._count = 0
        self._head = 0
        self._weights = None
        self._last_s = None
        self.samples = 0
        self.rejected = 0
        self._theta = theta0.copy()
        self._regressor = Regressor(self.n, self.m)

    # -- data ---------------------------------------------------------------------------
    def update(self, t: float, sheep_xy, dog_xy) -> bool:
        """Add one frame of poses taken at time ``t``; True when it was used.

        Frames with non-finite values, repeated or earlier time stamps are refused
        (counted in ``rejected``); a wrong shape raises ValueError.
        """
        xs = np.asarray(sheep_xy, dtype=float)
        xd = np.asarray(dog_xy, dtype=float).reshape(-1, 2) if self.m else np.zeros((0, 2))
        if xs.shape != (self.n, 2) or xd.shape != (self.m, 2):
            raise ValueError(
                f'expected sheep_xy ({self.n}, 2) and dog_xy ({self.m}, 2), got '
                f'{xs.shape} and {xd.shape}'
            )
        if not (np.isfinite(t) and np.isfinite(xs).all() and np.isfinite(xd).all()):
            self.rejected += 1
            return False
        if self._count and t <= self._last_t:
            self.rejected += 1
            return False
        slot = self._head
        self._times[slot], self._pos[slot], self._dogs[slot] = t, xs.ravel(), xd.ravel()
        self._head = (slot + 1) % self.frames
        self._count = min(self._count + 1, self.frames)
        self._last_t = float(t)
        if self._count == self.frames:
            self._accumulate()
        return True

    def _accumulate(self) -> None:
        order = (np.arange(self.frames) + self._head) % self.frames  # oldest first
        c = order[self.frames // 2]
        tau = self._times[order] - self._times[c]
        span = max(tau[-1] - tau[0], 1e-9)
        s = tau / span
        if self._weights is None or np.abs(s - self._last_s).max() > 1e-4:
            basis = np.stack((np.ones_like(s), s, s * s))  # (3, W)
            # Weights of a least-squares quadratic: the fit's value and slope at the centre
            # (reused while the stamps keep their spacing, as motion capture's do).
            self._weights = np.linalg.solve(basis @ basis.T, basis)
            self._last_s = s
        w = self._weights
        pos = self._pos[order]
        centre = (w[0] @ pos).reshape(self.n, 2)
        velocity = (w[1] @ pos) / span
        info, rhs, phi, finite = self._regressor(centre, self._dogs[c], velocity)
        if not finite:  # coincident agents
            self.rejected += 1
            return
        if self.max_speed is not None:
            info, rhs = self._unsaturated(info, rhs, phi, velocity)
        lam = self.forgetting
        self._info = lam * self._info + info
        self._rhs = lam * self._rhs + rhs
        self.samples += 1
        self._theta = None

    def _unsaturated(self, info, rhs, phi, velocity):
        """The frame's normal equations without the sheep seen at their speed cap."""
        fast = np.hypot(velocity[0::2], velocity[1::2]) > SATURATED * self.max_speed
        if not fast.any():
            return info, rhs
        self.saturated += int(fast.sum())
        keep = np.repeat(~fast, 2)
        rows = phi[keep]
        return rows.T @ rows, rows.T @ velocity[keep]

    def regressor(self, sheep_xy, dog_xy) -> np.ndarray:
        """(2n, 6) regressor at a state (a fresh array), e.g. to predict the velocity's
        spread phi_i Sigma phi_i^T; non-finite where two agents coincide."""
        xs = np.asarray(sheep_xy, dtype=float)
        xd = np.asarray(dog_xy, dtype=float)
        return self._regressor(xs, xd)[2].copy()

    # -- estimate -------------------------------------------------------------------------
    @property
    def theta(self) -> np.ndarray:
        """The posterior mean of the parameter vector (the prior before any data)."""
        if self._theta is None:
            a = self._prior_info + self._info
            self._theta = np.linalg.solve(a, self._prior_info @ self._theta0 + self._rhs)
        return self._theta

    @property
    def model(self) -> SheepModel:
        """The current estimate as a SheepModel (same attributes as the prior)."""
        return model_of(self.theta, self.prior)

    @property
    def covariance(self) -> np.ndarray:
        """Posterior covariance of theta (velocity noise ``noise_std`` per axis)."""
        return self.noise_std**2 * np.linalg.inv(self._prior_info + self._info)

    @property
    def excitation(self) -> Excitation:
        prior_var = self.noise_std**2 / np.diag(self._prior_info)
        return Excitation(np.diag(self.covariance) / prior_var)

    def report(self) -> dict:
        """The estimate for people (diagnostics, logs): model, each parameter's std and
        whether the data determine it, frames used and refused."""
        model, std = self.model, np.sqrt(np.diag(self.covariance))
        out = {
            'k_s': model.k_s,
            'k_g': model.k_g,
            'k_d': model.k_d,
            'r_s': model.r_s,
            'goal_x': model.goal[0],
            'goal_y': model.goal[1],
        }
        for name, s, known in zip(PARAMETERS, std, self.excitation.determined.values()):
            out[f'std.{name}'] = float(s)
            out[f'determined.{name}'] = known
        out.update(samples=self.samples, rejected=self.rejected, saturated=self.saturated)
        return out
