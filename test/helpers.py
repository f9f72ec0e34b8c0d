"""Test helpers: finite differences of h along simulated motion, brute-force QP."""

from itertools import combinations

import numpy as np

from herding_ros.sim.simulation import sheep_step


def barrier_derivatives_fd(ctrl, xs, xd, u, delta=5e-5, steps=20, sheep_max_speed=None):
    """h, hd, hdd by central differences of h along the motion with dogs at velocity u
    (the sheep saturating at ``sheep_max_speed`` when given)."""
    model = ctrl.model

    def h_at(t):
        x, d, dt = xs.copy(), xd.copy(), t / steps
        for _ in range(steps):
            x = sheep_step(model, x, d, u, dt, sheep_max_speed)
            d = d + dt * u
        return ctrl.barrier_values(x, d)[0]

    h0, hp, hm = h_at(0.0), h_at(delta), h_at(-delta)
    return h0, (hp - hm) / (2 * delta), (hp - 2 * h0 + hm) / delta**2


def brute_force_min_norm(A, b, u_nom=None, tol=1e-9):
    """min |u - u_nom|^2 s.t. A u <= b by enumerating active sets (small problems only)."""
    k = A.shape[1]
    u_nom = np.zeros(k) if u_nom is None else u_nom
    best = None
    if np.all(A @ u_nom <= b + tol):
        return u_nom.copy()
    for size in range(1, min(k, len(b)) + 1):
        for act in combinations(range(len(b)), size):
            Aa, ba = A[list(act)], b[list(act)]
            if np.linalg.matrix_rank(Aa) < size:
                continue
            lam = np.linalg.solve(Aa @ Aa.T, Aa @ u_nom - ba)
            u = u_nom - Aa.T @ lam
            if np.all(lam >= -tol) and np.all(A @ u <= b + 1e-7):
                if best is None or np.linalg.norm(u - u_nom) < np.linalg.norm(best - u_nom):
                    best = u
    return best
