"""Speed limits of single-integrator agents (a dog's offset point, a capped sheep).

One function for every place that saturates a planar velocity, so the study, the
simulator and the controllers cannot disagree on what "capped at v_max" means:
the norm of each row is scaled down to the cap, its direction kept.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

#: The cap that stands for "none" where a cap must be a number (a compiled function's
#: parameter): faster than any agent here, so the saturation never acts.
UNBOUNDED_SPEED = 1e9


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
    speed = ca.sqrt(ca.sum2(f ** 2) + 1e-12)
    return f * ca.repmat(max_speed / ca.fmax(max_speed, speed), 1, 2)
