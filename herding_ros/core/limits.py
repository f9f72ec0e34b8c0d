"""Speed limits of single-integrator agents (a dog's offset point, a capped sheep).

One function for every place that saturates a planar velocity, so the study, the
simulator and the controllers cannot disagree on what "capped at v_max" means:
the norm of each row is scaled down to the cap, its direction kept.
"""

from __future__ import annotations

import numpy as np


def cap_speed(u: np.ndarray, max_speed: float | None) -> np.ndarray:
    """Scale each row (vx, vy) of ``u`` down to ``max_speed`` keeping its direction.

    ``None`` means no cap (the paper's unbounded single integrators).
    """
    if max_speed is None:
        return u
    speed = np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
