"""Speed limits of single-integrator agents (a dog's offset point, a capped sheep).

One function for every place that saturates a planar velocity, so the study, the
simulator and the controllers cannot disagree on what "capped at v_max" means:
the norm of each row is scaled down to the cap, its direction kept.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

#: The cap that stands for "none" where a cap must be a number (a compiled function's
#: parameter): faster than any agent here, so the saturation never acts.  Everywhere
#: else "no cap" is None (and 0 in a ROS parameter, which cannot be None).
UNBOUNDED_SPEED = 1e9


def compiled_cap(cap: float | None) -> float:
    """A cap as a compiled function's parameter: None (no cap) is UNBOUNDED_SPEED; a cap
    is a finite positive number (inf is not how "no cap" is written)."""
    if cap is None:
        return UNBOUNDED_SPEED
    if not (math.isfinite(cap) and cap > 0):
        raise ValueError(f'a speed cap must be None (no cap) or a finite number > 0, got {cap!r}')
    return float(cap)


def cap_speed(u: np.ndarray, max_speed: float | None) -> np.ndarray:
    """Scale each row (vx, vy) of ``u`` down to ``max_speed`` keeping its direction.

    ``None`` means no cap (the paper's unbounded single integrators).
    """
    if max_speed is None:
        return u
    speed = np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))


def cap_speed_symbolic(f: ca.SX, max_speed) -> ca.SX:
    """``cap_speed`` of an (n, 2) CasADi expression, for rows derived by autodiff.

    ``max_speed`` may be a symbol (``UNBOUNDED_SPEED``: no cap).  The tiny constant
    under the root keeps the derivative finite at rest, where the cap is inactive.
    """
    speed = ca.sqrt(ca.sum2(f**2) + 1e-12)
    return f * ca.repmat(max_speed / ca.fmax(max_speed, speed), 1, 2)


#: The geofence stops a body centre this far beyond touching a wall from going on [m].
GEOFENCE_CLEARANCE = 0.02


def geofence(
    u: np.ndarray, points: np.ndarray, poses: np.ndarray, arena, margin: float, body: float
) -> tuple[np.ndarray, np.ndarray]:
    """The last check before the wheels: no dog drives off the table.

    ``u`` (m, 2) moves the offset points ``points``; ``poses`` (m, 3) are the robots'
    centres and headings.  An offset point within ``margin`` of an edge loses its
    velocity component across that edge outwards; a centre within ``body`` of an edge
    whose motion along its heading (v = e . u) would carry it outwards loses that part
    (v = 0, the turn kept: a body turning in place moves nowhere).  Returns the new
    velocities and which dogs were changed.  Nothing else is touched, so a QP's answer
    that keeps off the walls passes unchanged.
    """
    out = np.array(u, dtype=float, copy=True)
    if arena is None:
        return out, np.zeros(len(out), dtype=bool)
    xmin, xmax, ymin, ymax = arena
    lo, hi = np.array([xmin, ymin]), np.array([xmax, ymax])
    before = out.copy()
    near_lo, near_hi = points - lo < margin, hi - points < margin
    out[near_lo & (out < 0)] = 0.0
    out[near_hi & (out > 0)] = 0.0
    e = np.c_[np.cos(poses[:, 2]), np.sin(poses[:, 2])]
    v = np.einsum('ka,ka->k', e, out)
    centre_step = v[:, None] * e  # the centre's velocity
    outward = (
        ((poses[:, :2] - lo < body) & (centre_step < 0))
        | ((hi - poses[:, :2] < body) & (centre_step > 0))
    ).any(axis=1)
    out[outward] -= v[outward, None] * e[outward]
    return out, (out != before).any(axis=1)
