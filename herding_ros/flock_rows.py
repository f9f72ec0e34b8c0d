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
            A = -0.5 * ca.jacobian(hd, xd_v)
            hdd0 = ca.jtimes(hd, xs_v, F)
            b = 0.5 * (hdd0 + alpha * hd + beta * h)
            rows = ca.Function('flock_herd_rows', [xs_v, xd_v, e, g, F, zp, pp, alpha, beta],
                               [ca.densify(A.T), ca.densify(b), ca.densify(h), ca.densify(hd),
                                ca.densify(hdd0)])
            self._herd = self._mapped(rows.map('flock_herd_map', 'serial', n,
                                               [0, 1, 3, 4, 5, 6, 7, 8], []), compile_mode)
        # One dog-sheep pair: its block of A (2 numbers) and b.
        pairs = []
        if collision:
            pairs.append(('collision', n * m))
        if separation:
            pairs.append(('dog_separation', m * (m - 1) // 2))
        a_s, a_d, fa = ca.SX.sym('a_s', 2), ca.SX.sym('a_d', 2), ca.SX.sym('fa', 2)
        radius, gamma = ca.SX.sym('radius'), ca.SX.sym('gamma')
        hp = ca.sumsqr(a_s - a_d) - radius ** 2
        hp_d = ca.jtimes(hp, a_s, fa)                   # motion of the first agent (sheep) only
        pair = ca.Function('flock_pair_row', [a_s, a_d, fa, radius, gamma],
                           [-0.5 * ca.jacobian(hp, a_d).T, 0.5 * (hp_d + gamma * hp), hp, hp_d])
        self._pairs = {}
        for label, count in pairs:
            if count:
                self._pairs[label] = self._mapped(pair.map(f'flock_{label}_map', 'serial', count,
                                                           [3, 4], []), compile_mode)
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
        xs, xd, f = xs_flat.reshape(n, 2), xd_flat.reshape(m, 2), F.reshape(n, 2)
        start = self.n_herd
        if 'collision' in self._pairs:
            fn = self._pairs['collision'][0]
            fn.inputs[0][:] = np.repeat(xs, m, axis=0).ravel()       # pair (i, k) -> i*m + k
            fn.inputs[1][:] = np.tile(xd, (n, 1)).ravel()
            fn.inputs[2][:] = np.repeat(f, m, axis=0).ravel()
            fn.inputs[3][0], fn.inputs[4][0] = layout_params['collision'], p[8]
            blk, b, h, hd = fn()
            rows = slice(start, start + n * m)
            A4 = self.A[rows].reshape(n, m, m, 2)
            A4[:] = 0.0
            ar = np.arange(m)
            A4[:, ar, ar, :] = blk.reshape(n, m, 2)
            self.A[rows] = A4.reshape(n * m, 2 * m)
            self.b[rows], self.h[rows], self.hd[rows] = b, h, hd
            start += n * m
        if 'dog_separation' in self._pairs:
            fn = self._pairs['dog_separation'][0]
            i, j = self._sep_pairs
            fn.inputs[0][:] = xd[i].ravel()
            fn.inputs[1][:] = xd[j].ravel()
            fn.inputs[2][:] = 0.0                         # both agents are dogs: no drift
            fn.inputs[3][0], fn.inputs[4][0] = layout_params['dog_separation'], p[8]
            blk, b, h, hd = fn()
            rows = slice(start, start + len(i))
            self.A[rows] = 0.0
            blk = blk.reshape(-1, 2)
            r = np.arange(len(i))
            # h depends on both dogs: d h / d x_j = -d h / d x_i.
            self.A[start + r, 2 * j] = blk[:, 0]
            self.A[start + r, 2 * j + 1] = blk[:, 1]
            self.A[start + r, 2 * i] = -blk[:, 0]
            self.A[start + r, 2 * i + 1] = -blk[:, 1]
            self.b[rows], self.h[rows], self.hd[rows] = b, h, hd


def _stacked(f_i, e, n):
    """The flock velocity vector as seen by row i: f_i in slot i, zeros elsewhere."""
    return ca.vertcat(*[e[j] * f_i for j in range(n)])
