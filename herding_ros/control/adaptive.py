"""Adaptive control: a controller that learns the sheep model while it defends.

Every tick the policy feeds the observed poses to a ``SheepModelEstimator`` (prior:
the spec's nominal model), gives the controller the current estimate, and holds the
barrier rows against the error that estimate may still make in a sheep's velocity.
Two measures of that error: the spread the estimator believes (sigma, the std of the
model's predicted sheep velocity at this state along a given direction, from
phi_i Sigma phi_i^T with the posterior covariance Sigma), and the error actually made
(``residual``: over each tick the sheep's displacement against the model's
prediction, a disturbance observer).

* Zones and pens, per sheep (the ``ZoneMargins`` row modifier): sheep i is kept
  a margin farther from each zone (deeper inside each pen)

      margin_iz = adaptive_margin x (c_z sigma_iz + max(0, residual_i . d_iz))

  capped at half the disc's radius, d_iz the unit vector from the sheep to the
  zone's centre (from the pen's centre for a pen), c_z = ``adaptive_zone_stds``, and
  ``adaptive_margin`` the time in seconds over which that velocity error is allowed
  to accumulate into position.  Per sheep and along its own line, so that one
  poorly known sheep far from a zone does not widen the zone for the whole flock.
* Collision rows, per pair (the ``VelocityErrorMargin`` row modifier): each row
  near contact gives up c standard deviations of the error along the pair's own line
  (c = ``adaptive_collision_margin``) plus the residual's part closing on the dog: a
  robust barrier row that fades out beyond contact, so that a race to the flock is
  not slowed by it.

Before any data the prior's spread gives wide margins and the residual catches the
sheep the prior misjudges most (one fleeing a dog far more slowly than the prior
says); as the flock moves (and the dogs' own motion, which the controller drives,
excites k_D) both shrink.

The estimate the controller is given is kept within a factor ``TRUST`` of the
prior for each gain: a transient of a noisy start must not switch a barrier off
(k_D -> 0 would leave the dogs without influence in the model).
"""

from __future__ import annotations

import numpy as np

from herding_ros.core.controller import HerdingController
from herding_ros.core.estimation import SheepModelEstimator
from herding_ros.core.limits import cap_speed
from herding_ros.core.model import CoincidentAgentsError, SheepModel
from herding_ros.core.result import ControlResult
from herding_ros.core.row_modifiers import VelocityErrorMargin, ZoneMargins

#: Each gain the controller uses stays within this factor of the prior's.
TRUST = 4.0
#: The uncertainty margin never exceeds this fraction of a zone's (pen's) radius.
MAX_MARGIN_FRACTION = 0.5


def trusted(estimate: SheepModel, prior: SheepModel) -> SheepModel:
    """``estimate`` with each gain clipped to [prior / TRUST, prior x TRUST]."""

    def clip(value: float, ref: float) -> float:
        return float(np.clip(value, ref / TRUST, ref * TRUST)) if ref > 0 else float(value)

    return SheepModel(
        k_s=clip(estimate.k_s, prior.k_s),
        k_g=clip(estimate.k_g, prior.k_g),
        k_d=clip(estimate.k_d, prior.k_d),
        r_s=clip(estimate.r_s, prior.r_s),
        goal=estimate.goal,
    )


def velocity_covariance(
    estimator: SheepModelEstimator, sheep_xy: np.ndarray, dog_xy: np.ndarray
) -> np.ndarray:
    """(n, 2, 2): each sheep's predicted-velocity covariance at this state [m^2/s^2]."""
    sheep = np.asarray(sheep_xy, float)
    phi = estimator.regressor(sheep, dog_xy)
    if not np.isfinite(phi).all():
        return np.zeros((len(sheep), 2, 2))
    phi = phi.reshape(len(sheep), 2, -1)
    return np.einsum('iaj,jk,ibk->iab', phi, estimator.covariance, phi)


class AdaptivePolicy:
    """Wraps a kind's per-tick policy: estimate, hand the estimate over, widen margins.

    The discs are the controller's own (already with the kind's fixed margin), read
    each tick; each sheep's uncertainty margin goes on top of them in its own rows.
    Poses reach the estimator either here, time-stamped by the tick count, or from
    outside through ``observe`` (a node feeding it at motion-capture rate): once
    ``observe`` has been called the policy stops feeding it itself.
    """

    def __init__(
        self,
        inner,
        controller: HerdingController,
        prior: SheepModel,
        n_sheep: int,
        n_dogs: int,
        control_rate: float,
        adaptive_margin: float,
        adaptive_window: float,
        collision_margin: float,
        zone_stds: float,
    ) -> None:
        self.inner, self.controller, self.prior = inner, controller, prior
        # The velocity fit's frames, one per tick (odd, at least 5): the first estimate comes this
        # late, and a race to a flock is often decided within half a second.
        frames = max(5, 2 * int(round(0.5 * adaptive_window * control_rate)) + 1)
        # Sheep robots at their speed cap say nothing about the gains (the estimator leaves
        # those frames out).
        self.estimator = SheepModelEstimator(
            n_sheep, n_dogs, prior=prior, frames=frames, max_speed=controller.sheep_max_speed
        )
        self.dt = 1.0 / float(control_rate)
        self.adaptive_margin = float(adaptive_margin)
        self.collision_margin = float(collision_margin)
        self.zone_stds = float(zone_stds)
        self._ticks = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._external = False
        self.margin = 0.0
        # The rows' parts this policy owns and feeds each tick, then the kind's own.
        self.velocity_error = VelocityErrorMargin(collision_margin)
        self.zone_margin_rows = ZoneMargins()
        self.modifiers = (self.velocity_error, self.zone_margin_rows, *inner.modifiers)

    def observe(self, t: float, sheep_xy, dog_xy) -> bool:
        """Feed one frame of poses (time ``t`` in s) from outside the control loop."""
        self._external = True
        return self.estimator.update(t, sheep_xy, dog_xy)

    def zone_margins(
        self, sheep: np.ndarray, cov: np.ndarray, residual: np.ndarray | None
    ) -> np.ndarray:
        """(zones + pens, n): how far each sheep is kept from each disc [m].

        Sheep i's margin for disc z is adaptive_margin x (c sigma_iz + its observed
        error towards the disc), c = adaptive_zone_stds, sigma_iz the std of its
        predicted velocity along its line to the disc's centre (inwards for a zone,
        outwards for a pen), capped at MAX_MARGIN_FRACTION of the radius.
        """
        zones, pens = self.controller.zones, self.controller.pens
        out = np.zeros((len(zones) + len(pens), len(sheep)))
        for k, disc in enumerate(zones + pens):
            off = np.asarray(disc.center) - sheep  # towards the centre
            danger = off / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-12)
            if k >= len(zones):  # a pen: leaving it is the risk
                danger = -danger
            sigma = np.sqrt(np.maximum(np.einsum('ia,iab,ib->i', danger, cov, danger), 0.0))
            speed = self.zone_stds * sigma
            if residual is not None:
                speed = speed + np.maximum(np.einsum('ia,ia->i', danger, residual), 0.0)
            out[k] = np.minimum(self.adaptive_margin * speed, MAX_MARGIN_FRACTION * disc.radius)
        return out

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
        margins = self.zone_margins(sheep, cov, residual)
        self.margin = float(margins.max(initial=0.0))
        self.zone_margin_rows.update(margins)
        self.velocity_error.update(cov, residual)
        return self.inner(sheep_xy, dog_xy)
