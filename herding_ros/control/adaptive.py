"""Adaptive control: a controller that learns the sheep model while it defends.

Every tick the policy feeds the observed poses to a ``SheepModelEstimator`` (prior:
the spec's nominal model), gives the controller the current estimate, and widens
every zone (narrows every pen) by a margin that grows with the estimate's
uncertainty, so that safety does not rest on a gain the data have not pinned down:

    margin = 2 sigma_v x adaptive_margin       (capped at half the zone radius)

where sigma_v is the largest standard deviation, over sheep and axes, of the
model's predicted sheep velocity at this state (phi_i Sigma phi_i^T with the
estimator's posterior covariance Sigma), and ``adaptive_margin`` the time in
seconds over which that velocity error is allowed to accumulate into position.
The collision rows hold the closing speed against the model's sheep velocity; an
error e in it is absorbed when each row gives up c standard deviations of e along
the pair's own line (c = ``adaptive_collision_margin``, its default in ControlSpec;
``HerdingController.set_sheep_velocity_error``): a robust barrier row, per pair, so
that one poorly known sheep next to a dog does not push every dog off every sheep,
and only near contact, so that a race to the flock is not slowed by it.  The spread
is a belief; the error actually made is observed too: over each tick the sheep's
displacement against the model's prediction (``residual``), whose part towards a dog
the rows also give up.  Before any data the prior's spread gives a wide margin, and
the residual catches the sheep the prior misjudges most (one fleeing a dog far more
slowly than the prior says); as the flock moves (and the dogs' own motion, which the
controller drives, excites k_D) both shrink.

The estimate the controller is given is kept within a factor ``TRUST`` of the
prior for each gain: a transient of a noisy start must not switch a barrier off
(k_D -> 0 would leave the dogs without influence in the model).
"""

from __future__ import annotations

import numpy as np

from herding_ros.core.barriers import Pen, ProtectedZone
from herding_ros.core.controller import ControlResult, HerdingController
from herding_ros.core.estimation import SheepModelEstimator
from herding_ros.core.limits import cap_speed
from herding_ros.core.model import CoincidentAgentsError, SheepModel

#: Each gain the controller uses stays within this factor of the prior's.
TRUST = 4.0
#: The uncertainty margin never exceeds this fraction of a zone's (pen's) radius.
MAX_MARGIN_FRACTION = 0.5


def trusted(estimate: SheepModel, prior: SheepModel) -> SheepModel:
    """``estimate`` with each gain clipped to [prior / TRUST, prior x TRUST]."""
    def clip(value: float, ref: float) -> float:
        return float(np.clip(value, ref / TRUST, ref * TRUST)) if ref > 0 else float(value)
    return SheepModel(k_s=clip(estimate.k_s, prior.k_s), k_g=clip(estimate.k_g, prior.k_g),
                      k_d=clip(estimate.k_d, prior.k_d), r_s=clip(estimate.r_s, prior.r_s),
                      goal=estimate.goal)


def velocity_covariance(estimator: SheepModelEstimator, sheep_xy: np.ndarray,
                        dog_xy: np.ndarray) -> np.ndarray:
    """(n, 2, 2): each sheep's predicted-velocity covariance at this state [m^2/s^2]."""
    sheep = np.asarray(sheep_xy, float)
    phi = estimator.regressor(sheep, dog_xy)
    if not np.isfinite(phi).all():
        return np.zeros((len(sheep), 2, 2))
    phi = phi.reshape(len(sheep), 2, -1)
    return np.einsum('iaj,jk,ibk->iab', phi, estimator.covariance, phi)


def largest_std(covariance: np.ndarray) -> float:
    """The largest per-axis std in a stack of velocity covariances [m/s]."""
    return float(np.sqrt(max(np.diagonal(covariance, axis1=1, axis2=2).max(initial=0.0), 0.0)))


class AdaptivePolicy:
    """Wraps a kind's per-tick policy: estimate, hand the estimate over, widen margins.

    ``zones`` and ``pens`` are the controller's own barrier discs (already with the
    kind's fixed margin); the uncertainty margin is added on top of them each tick.
    Poses reach the estimator either here, time-stamped by the tick count, or from
    outside through ``observe`` (a node feeding it at motion-capture rate): once
    ``observe`` has been called the policy stops feeding it itself.
    """

    def __init__(self, inner, controller: HerdingController, prior: SheepModel,
                 n_sheep: int, n_dogs: int, control_rate: float,
                 adaptive_margin: float, adaptive_window: float,
                 collision_margin: float) -> None:
        self.inner, self.controller, self.prior = inner, controller, prior
        # The velocity window in ticks (odd, at least 5): the first estimate comes this
        # late, and a race to a flock is often decided within half a second.
        window = max(5, 2 * int(round(0.5 * adaptive_window * control_rate)) + 1)
        self.estimator = SheepModelEstimator(n_sheep, n_dogs, prior=prior, window=window)
        self.dt = 1.0 / float(control_rate)
        self.adaptive_margin = float(adaptive_margin)
        self.collision_margin = float(collision_margin)
        self._zones = list(controller.zones)
        self._pens = list(controller.pens)
        self._ticks = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._external = False
        self.margin = 0.0

    def observe(self, t: float, sheep_xy, dog_xy) -> bool:
        """Feed one frame of poses (time ``t`` in s) from outside the control loop."""
        self._external = True
        return self.estimator.update(t, sheep_xy, dog_xy)

    def _inflate(self, margin: float) -> None:
        frac = MAX_MARGIN_FRACTION
        zones = [ProtectedZone(z.center, z.radius + min(margin, frac * z.radius))
                 for z in self._zones]
        pens = [Pen(p.center, p.radius - min(margin, frac * p.radius)) for p in self._pens]
        self.controller.set_zones(zones, pens)

    def residual(self, sheep: np.ndarray, dogs: np.ndarray) -> np.ndarray | None:
        """The model's velocity error over the last tick: the sheep's displacement per
        tick minus the model's velocity at the tick's two ends (mean), with the model
        the controller used; None on the first tick or where agents coincide."""
        last, self._last = self._last, (sheep.copy(), dogs.copy())
        if last is None:
            return None
        model, cap = self.controller.model, self.controller.sheep_max_speed
        try:
            predicted = 0.5 * (model.velocity(*last) + model.velocity(sheep, dogs))
        except CoincidentAgentsError:
            return None
        if cap is not None:
            predicted = cap_speed(predicted, cap)
        residual = (sheep - last[0]) / self.dt - predicted
        return residual if np.isfinite(residual).all() else None

    def __call__(self, sheep_xy: np.ndarray, dog_xy: np.ndarray) -> ControlResult:
        sheep = np.asarray(sheep_xy, dtype=float)
        dogs = np.asarray(dog_xy, dtype=float).reshape(-1, 2)
        if not self._external:
            self.estimator.update(self._ticks * self.dt, sheep, dogs)
        self._ticks += 1
        residual = self.residual(sheep, dogs)
        self.controller.set_model(trusted(self.estimator.model, self.prior))
        cov = velocity_covariance(self.estimator, sheep, dogs)
        self.margin = 2.0 * largest_std(cov) * self.adaptive_margin
        self._inflate(self.margin)
        if self.controller.collision_barrier is not None:
            self.controller.set_sheep_velocity_error(cov, self.collision_margin, residual)
        return self.inner(sheep_xy, dog_xy)
