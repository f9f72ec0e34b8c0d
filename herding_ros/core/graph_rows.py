"""Barrier rows as one compiled CasADi graph: the fastest builder for small problems.

A row builder turns the controller's position and parameter buffers into the rows
A u <= b and the barrier values h.  Two builders share one interface, so
``HerdingController`` never asks which one it holds:

* ``evaluate()`` -> (A, b, h, finite, min_soft_h, min_collision_h), the arrays
  owned by the builder and overwritten by the next call;
* ``values()`` -> (h, hd, hdd with the dogs at rest), for the p1/p2 conditions;
* attributes ``rows`` (the layout: slices per barrier, soft mask), ``n_rows``,
  ``compiled``.

``GraphRows`` (this module) derives every row of every barrier in one graph;
``FlockRows`` (flock_rows.py) maps per-sheep functions over a large flock.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from herding_ros.core.barriers import derive_rows
from herding_ros.core.codegen import BufferedFunction, maybe_compile
from herding_ros.core.limits import cap_speed_symbolic


def _row_summary(rows) -> ca.SX:
    """[sum of A and b, min h of the soft rows, min h of the collision rows], computed in C.

    The sum is finite exactly when every row is (barring overflow), so one scalar
    replaces two numpy reductions per tick; the minima feed ``ControlResult``.
    """

    def minimum(mask) -> ca.SX:
        index = np.flatnonzero(mask).tolist()
        return ca.mmin(rows.h[index]) if index else ca.SX(math.inf)

    collision = np.zeros(rows.h.shape[0], dtype=bool)
    if 'collision' in rows.slices:
        collision[rows.slices['collision']] = True
    return ca.vertcat(
        ca.sum1(ca.sum2(rows.A)) + ca.sum1(rows.b), minimum(rows.soft), minimum(collision)
    )


class GraphRows:
    """Every row in one compiled graph, reading the controller's buffers in place."""

    def __init__(
        self,
        model,
        labelled,
        param_slices: dict,
        xs: np.ndarray,
        xd: np.ndarray,
        p: np.ndarray,
        compile_mode,
        capped: bool = False,
    ) -> None:
        n, m = xs.size // 2, xd.size // 2
        self.n_dogs = m
        xs_v, xd_v = ca.SX.sym('xs', 2 * n), ca.SX.sym('xd', 2 * m)
        xs_s, xd_s = ca.reshape(xs_v, 2, n).T, ca.reshape(xd_v, 2, m).T
        ps = ca.SX.sym('p', p.size)
        f = model.symbolic_velocity(xs_s, xd_s, [ps[i] for i in range(6)])
        if capped:  # the sheep robots' top speed: the last parameter
            f = cap_speed_symbolic(f, ps[p.size - 1])
        with_params = [(label, barrier, ps[param_slices[label]]) for label, barrier in labelled]
        rows = derive_rows(with_params, xs_s, xd_s, f, ps[6], ps[7], ps[8])
        self.rows = rows
        self.n_rows = rows.h.shape[0]
        tick = ca.Function(
            'herding_rows',
            [xs_v, xd_v, ps],
            [ca.densify(rows.A.T), ca.densify(rows.b), ca.densify(rows.h), _row_summary(rows)],
        )
        diag = ca.Function(
            'herding_diag',
            [xs_v, xd_v, ps],
            [ca.densify(rows.h), ca.densify(rows.hd), ca.densify(rows.hdd0)],
        )
        tick, self.compiled = maybe_compile(tick, compile_mode)
        self._tick = BufferedFunction(tick)
        self._diag = BufferedFunction(diag)
        for fn in (self._tick, self._diag):
            for i, buffer in enumerate((xs, xd, p)):
                fn.bind_input(i, buffer)

    def evaluate(self):
        at, b, h, summary = self._tick()  # reads the bound buffers in place
        A = at.reshape(self.n_rows, 2 * self.n_dogs)  # column-major A.T is row-major A
        total, min_soft, min_collision = summary.tolist()
        return A, b, h, math.isfinite(total), min_soft, min_collision

    def values(self):
        return self._diag()
