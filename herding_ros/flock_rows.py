"""Barrier rows for large flocks: one small autodiff'd function per sheep, mapped.

The single-graph builder (``barriers.derive_rows``) unrolls every sheep pair of
every row into one expression: ideal at 10 x 10 (compiled, microseconds), but at
100 sheep x 20 dogs the graph takes seconds to build and minutes to compile.  The
rows of a zone or pen are per sheep, and each depends on the others only through
the sheep model, so here:

1. one function gives sheep i's velocity f_i from all positions (the self pair is
   masked with a one-hot selector e_i), mapped over the flock to get every f_j;
2. one function gives sheep i's rows of every zone and pen by autodiff of its h:
   hd = dh/dx f_i(X), A = -d(hd)/dx_D, b = d(hd)/dX_S . F + alpha hd + beta h, with
   the numeric velocities F as the direction of the Jacobian-vector product;
3. one function per dog-sheep (and dog-dog) pair gives that pair's collision row.

Each is compiled once as a loop (CasADi ``map``), so work and code size grow as
n (n + m), not as a graph of that size.  Rows come out in the same order and
with the same values as the single graph (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from herding_ros.codegen import BufferedFunction, maybe_compile
from herding_ros.model import SheepModel


@dataclass
class RowLayout:
    """What the controller needs to know about the rows besides their values."""

    degree: np.ndarray
    soft: np.ndarray
    slices: dict


def _velocity_of_selected(model: SheepModel, xs_v, xd_v, e, g):
    """f_i of the sheep selected by one-hot e, from flat positions (self pair masked)."""
    n, m = e.shape[0], xd_v.shape[0] // 2
    xs, xd = ca.reshape(xs_v, 2, n), ca.reshape(xd_v, 2, m)          # columns are agents
    xi = xs @ e
    k_s, k_g, k_d, r_s, gx, gy = (g[i] for i in range(6))
    d_s = xs - ca.repmat(xi, 1, n)
    r2_s = ca.sum1(d_s * d_s) + e.T                 # the self pair gets r^2 = 1, d = 0
    coh = (1 - r_s ** 3 / (r2_s * ca.sqrt(r2_s)))
    f = k_s * (d_s @ coh.T) + k_g * (ca.vertcat(gx, gy) - xi)
    d_d = ca.repmat(xi, 1, m) - xd
    r2_d = ca.sum1(d_d * d_d)
    f = f + k_d * (d_d @ (1 / (r2_d * ca.sqrt(r2_d))).T)
    return f, xi


class PerSheepRows:
    """Rows of zones, pens, collision and dog separation for an n x m problem, mapped."""

    def __init__(self, model: SheepModel, n: int, m: int, n_zones: int, n_pens: int,
                 collision: bool, separation: bool, compile_mode='auto') -> None:
        self.n, self.m, self.nz, self.np_ = n, m, n_zones, n_pens
        self.collision, self.separation = collision, separation
        xs_v, xd_v = ca.SX.sym('xs', 2 * n), ca.SX.sym('xd', 2 * m)
        e, g = ca.SX.sym('e', n), ca.SX.sym('g', 6)
        f_i, xi = _velocity_of_selected(model, xs_v, xd_v, e, g)
        vel = ca.Function('flock_velocity', [xs_v, xd_v, e, g], [f_i])
        self._vel = self._mapped(vel.map('flock_velocity_map', 'serial', n, [0, 1, 3], []),
                                 compile_mode)
        # Rows of sheep i for every zone and pen.
        F = ca.SX.sym('F', 2 * n)
        zp, pp = ca.SX.sym('zp', 3 * n_zones), ca.SX.sym('pp', 3 * n_pens)
        alpha, beta = ca.SX.sym('alpha'), ca.SX.sym('beta')
        hs = [ca.sumsqr(xi - zp[3 * z:3 * z + 2]) - zp[3 * z + 2] ** 2 for z in range(n_zones)]
        hs += [pp[3 * z + 2] ** 2 - ca.sumsqr(xi - pp[3 * z:3 * z + 2]) for z in range(n_pens)]
        self.n_herd = len(hs) * n
        if hs:
            h = ca.vertcat(*hs)
            hd = ca.jtimes(h, xs_v, _stacked(f_i, e, n))      # dh/dx_i . f_i(X)
            # One gradient (reverse mode) per barrier row: cheaper than a 2m-wide Jacobian.
            A = -0.5 * ca.vertcat(*[ca.gradient(hd[r], xd_v).T for r in range(hd.shape[0])])
            hdd0 = ca.jtimes(hd, xs_v, F)
            b = 0.5 * (hdd0 + alpha * hd + beta * h)
            rows = ca.Function('flock_herd_rows', [xs_v, xd_v, e, g, F, zp, pp, alpha, beta],
                               [ca.densify(A.T), ca.densify(b), ca.densify(h), ca.densify(hd),
                                ca.densify(hdd0)])
            self._herd = self._mapped(rows.map('flock_herd_map', 'serial', n,
                                               [0, 1, 3, 4, 5, 6, 7, 8], []), compile_mode)
        # Collision rows of sheep i against every dog (m rows, each with one 2-wide block),
        # and one dog-dog pair per call for the separation rows.
        x_one, f_one = ca.SX.sym('x_one', 2), ca.SX.sym('f_one', 2)
        radius, gamma = ca.SX.sym('radius'), ca.SX.sym('gamma')
        xd_cols = ca.reshape(xd_v, 2, m)
        hc = ca.vertcat(*[ca.sumsqr(x_one - xd_cols[:, k]) - radius ** 2 for k in range(m)])
        hc_d = ca.jtimes(hc, x_one, f_one)              # motion of the sheep only
        blocks = -0.5 * ca.vertcat(*[ca.jacobian(hc[k], xd_v[2 * k:2 * k + 2]).T
                                     for k in range(m)])
        self._pairs = {}
        if collision:
            col = ca.Function('flock_collision_rows', [x_one, xd_v, f_one, radius, gamma],
                              [blocks, 0.5 * (hc_d + gamma * hc), hc, hc_d])
            self._pairs['collision'] = self._mapped(
                col.map('flock_collision_map', 'serial', n, [1, 3, 4], []), compile_mode)
        a_s, a_d = ca.SX.sym('a_s', 2), ca.SX.sym('a_d', 2)
        hp = ca.sumsqr(a_s - a_d) - radius ** 2
        pair = ca.Function('flock_pair_row', [a_s, a_d, radius, gamma],
                           [-0.5 * ca.jacobian(hp, a_d).T, 0.5 * gamma * hp, hp])
        n_sep = m * (m - 1) // 2
        if separation and n_sep:
            self._pairs['dog_separation'] = self._mapped(
                pair.map('flock_separation_map', 'serial', n_sep, [2, 3], []), compile_mode)
        pairs = [(label, count) for label, count in (('collision', n * m),
                                                     ('dog_separation', n_sep))
                 if label in self._pairs]
        parts = [self._vel, *self._pairs.values()] + ([self._herd] if hs else [])
        self.compiled = all(compiled for _, compiled in parts)
        self._vel[0].inputs[2][:] = np.eye(n).ravel()
        if hs:
            self._herd[0].inputs[2][:] = np.eye(n).ravel()
        self.n_rows = self.n_herd + sum(c for _, c in pairs)
        self.A = np.zeros((self.n_rows, 2 * m))
        self.b = np.zeros(self.n_rows)
        self.h = np.zeros(self.n_rows)
        self.hd = np.zeros(self.n_rows)
        self.hdd0 = np.zeros(self.n_rows)
        slices, start = {}, 0
        for z in range(n_zones):
            slices[f'zone{z}'] = slice(start, start + n)
            start += n
        for z in range(n_pens):
            slices[f'pen{z}'] = slice(start, start + n)
            start += n
        for label, count in pairs:
            slices[label] = slice(start, start + count)
            start += count
        degree = np.r_[np.full(self.n_herd, 2), np.full(self.n_rows - self.n_herd, 1)]
        self.layout = RowLayout(degree.astype(int), degree == 2, slices)
        self._sep_pairs = np.triu_indices(m, 1)           # same order as DogDogSeparation
        self._ar = np.arange(m)
        col = self.layout.slices.get('collision', slice(0, 0))
        self._col_view = self.A[col].reshape(-1, m, m, 2) if collision else None

    @staticmethod
    def _mapped(fn: ca.Function, mode) -> tuple[BufferedFunction, bool]:
        compiled_fn, compiled = maybe_compile(fn, mode)
        return BufferedFunction(compiled_fn), compiled

    def evaluate(self, xs_flat: np.ndarray, xd_flat: np.ndarray, p: np.ndarray,
                 layout_params: dict) -> None:
        """Fill self.A, self.b, self.h (and hd, hdd0) for one state."""
        n, m = self.n, self.m
        vel = self._vel[0]
        vel.inputs[0][:] = xs_flat
        vel.inputs[1][:] = xd_flat
        vel.inputs[3][:] = p[:6]
        F = vel()[0]                                     # (2, n) column-major = [f1x, f1y, ...]
        self.velocities = F
        if self.n_herd:
            herd = self._herd[0]
            herd.inputs[0][:] = xs_flat
            herd.inputs[1][:] = xd_flat
            herd.inputs[3][:] = p[:6]
            herd.inputs[4][:] = F
            herd.inputs[5][:] = layout_params['zones']
            herd.inputs[6][:] = layout_params['pens']
            herd.inputs[7][0], herd.inputs[8][0] = p[6], p[7]
            at, b, h, hd, hdd = herd()
            k = self.nz + self.np_
            # map output: sheep-major (i, barrier); the controller wants barrier-major.
            self.A[:self.n_herd] = at.reshape(n, k, 2 * m).transpose(1, 0, 2).reshape(-1, 2 * m)
            for dst, src in ((self.b, b), (self.h, h), (self.hd, hd), (self.hdd0, hdd)):
                dst[:self.n_herd] = src.reshape(n, k).T.ravel()
        start = self.n_herd
        if 'collision' in self._pairs:
            fn = self._pairs['collision'][0]
            fn.inputs[0][:] = xs_flat                    # mapped over sheep: row i*m + k
            fn.inputs[1][:] = xd_flat
            fn.inputs[2][:] = F
            fn.inputs[3][0], fn.inputs[4][0] = layout_params['collision'], p[8]
            blk, b, h, hd = fn()
            rows = slice(start, start + n * m)
            # Only the dog-k block of row (i, k) is non-zero; the zeros were set at construction.
            self._col_view[:, self._ar, self._ar, :] = blk.reshape(n, m, 2)
            self.b[rows], self.h[rows], self.hd[rows] = b, h, hd
            start += n * m
        if 'dog_separation' in self._pairs:
            fn = self._pairs['dog_separation'][0]
            i, j = self._sep_pairs
            xd = xd_flat.reshape(m, 2)
            fn.inputs[0][:] = xd[i].ravel()
            fn.inputs[1][:] = xd[j].ravel()
            fn.inputs[2][0], fn.inputs[3][0] = layout_params['dog_separation'], p[8]
            blk, b, h = fn()
            blk = blk.reshape(-1, 2)
            r = start + np.arange(len(i))
            # h depends on both dogs: d h / d x_i = -d h / d x_j.
            self.A[r, 2 * j], self.A[r, 2 * j + 1] = blk[:, 0], blk[:, 1]
            self.A[r, 2 * i], self.A[r, 2 * i + 1] = -blk[:, 0], -blk[:, 1]
            self.b[r], self.h[r], self.hd[r] = b, h, 0.0


def _stacked(f_i, e, n):
    """The flock velocity vector as seen by row i: f_i in slot i, zeros elsewhere."""
    return ca.vertcat(*[e[j] * f_i for j in range(n)])
