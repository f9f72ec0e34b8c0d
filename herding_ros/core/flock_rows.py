"""Barrier rows for large flocks: small per-sheep CasADi functions, mapped, in two passes.

The single-graph builder (``barriers.derive_rows``) unrolls every sheep pair of
every row into one expression: ideal at 10 x 10 (compiled, microseconds), but at
100 sheep x 20 dogs the graph takes seconds to build and minutes to compile.  The
rows of a zone or pen are per sheep, and each depends on the others only through
the sheep model.  With h = h(x_i) and dogs at rest,

    hd = dh/dx_i . f_i,    hdd = f_i' (d2h/dx_i2) f_i + dh/dx_i . w_i + dh/dx_i . (df_i/dx_D) u,

where w_i = sum_j (df_i/dx_Sj) f_j is the flock's own acceleration of sheep i.  So:

1. **pass 1**, mapped over the flock: f_i from all positions (the self pair masked
   with a one-hot selector e_i), and the pair quantities 1/r^3 and 1/r^2 of sheep i
   to every other sheep, kept in a buffer the second pass reads in place;
2. **pass 2**, mapped over the flock: w_i as a Jacobian-vector product with the
   numeric velocities F.  Its sheep-pair part is written out from the pass-1 pair
   quantities (the forward derivative of (1 - R_S^3/r^3) d along the relative
   velocity), so no square root or division is computed twice; its dog and goal
   parts, and then hd, A and b, come from h by CasADi autodiff;
3. one function per dog-sheep (and dog-dog) pair gives that pair's collision row.

Work and code size grow as n (n + m), not as a graph of that size.  Rows come out
in the same order and with the same values as the single graph (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from herding_ros.core.barriers import collision_barrier
from herding_ros.core.codegen import BufferedFunction, maybe_compile


@dataclass
class RowLayout:
    """What the controller needs to know about the rows besides their values."""

    degree: np.ndarray
    soft: np.ndarray
    slices: dict


def _velocity_of_selected(xs_v, xd_v, e, g):
    """f_i of the sheep selected by one-hot e, and its pair quantities [1/r^3; 1/r^2].

    The self pair gets r^2 = 1 and d = 0, so it adds nothing and stays finite.
    """
    n, m = e.shape[0], xd_v.shape[0] // 2
    xs, xd = ca.reshape(xs_v, 2, n), ca.reshape(xd_v, 2, m)  # columns are agents
    xi = xs @ e
    k_s, k_g, k_d, r_s, gx, gy = (g[i] for i in range(6))
    d_s = xs - ca.repmat(xi, 1, n)
    r2_s = ca.sum1(d_s * d_s) + e.T
    root = ca.sqrt(r2_s)
    inv_r3 = 1 / (r2_s * root)
    f = k_s * (d_s @ (1 - r_s**3 * inv_r3).T) + k_g * (ca.vertcat(gx, gy) - xi)
    f = f + _dog_push(xi, xd, k_d)
    return f, ca.vertcat(inv_r3.T, (inv_r3 * root).T)


def _dog_push(xi, xd_cols, k_d):
    """k_D sum_k (x_i - x_Dk) / |x_i - x_Dk|^3: the dogs' repulsion of one sheep."""
    m = xd_cols.shape[1]
    d_d = ca.repmat(xi, 1, m) - xd_cols
    r2_d = ca.sum1(d_d * d_d)
    return k_d * (d_d @ (1 / (r2_d * ca.sqrt(r2_d))).T)


def _flock_acceleration(xi, fi, xs_v, F, pair, xd_v, g):
    """w_i = sum_j (df_i/dx_Sj) f_j, the sheep's acceleration with the dogs at rest.

    Sheep pairs: d/dt [(1 - a q) d] = (1 - a q) dd + 1.5 a q (2 d.dd / r^2) d with
    q = 1/r^3, a = R_S^3, d = x_j - x_i, dd = f_j - f_i (the pass-1 q and 1/r^2 are
    reused).  Goal and dogs: forward-mode autodiff of their terms along f_i.
    """
    n = xs_v.shape[0] // 2
    k_s, k_g, k_d, r_s = (g[i] for i in range(4))
    d = ca.reshape(xs_v, 2, n) - ca.repmat(xi, 1, n)
    dd = ca.reshape(F, 2, n) - ca.repmat(fi, 1, n)
    q, inv_r2 = pair[:n].T, pair[n:].T
    dq = -3.0 * q * inv_r2 * ca.sum1(d * dd)  # d/dt of 1/r^3
    a = r_s**3
    w = k_s * (dd @ (1 - a * q).T - a * (d @ dq.T))
    xd_cols = ca.reshape(xd_v, 2, xd_v.shape[0] // 2)
    return w - k_g * fi + ca.jtimes(_dog_push(xi, xd_cols, k_d), xi, fi)


class PerSheepRows:
    """Rows of zones, pens, collision and dog separation for an n x m problem, mapped."""

    def __init__(
        self,
        n: int,
        m: int,
        n_zones: int,
        n_pens: int,
        collision: bool,
        separation: bool,
        compile_mode='auto',
        collision_form: str = 'squared',
    ) -> None:
        self.n, self.m, self.nz, self.np_ = n, m, n_zones, n_pens
        self.collision, self.separation = collision, separation
        xs_v, xd_v = ca.SX.sym('xs', 2 * n), ca.SX.sym('xd', 2 * m)
        e, g = ca.SX.sym('e', n), ca.SX.sym('g', 6)
        f_sel, pair_sel = _velocity_of_selected(xs_v, xd_v, e, g)
        vel = ca.Function('flock_velocity', [xs_v, xd_v, e, g], [f_sel, pair_sel])
        self._vel = self._mapped(
            vel.map('flock_velocity_map', 'serial', n, [0, 1, 3], []), compile_mode
        )
        has_herd = self._build_herding(xs_v, xd_v, g, compile_mode)
        self._pairs = {}
        if collision:
            self._pairs['collision'] = self._collision_rows(xd_v, collision_form, compile_mode)
        n_sep = m * (m - 1) // 2
        if separation and n_sep:
            self._pairs['dog_separation'] = self._separation_rows(n_sep, compile_mode)
        pairs = [
            (label, count)
            for label, count in (('collision', n * m), ('dog_separation', n_sep))
            if label in self._pairs
        ]
        parts = [self._vel, *self._pairs.values()] + ([self._herd] if has_herd else [])
        self.compiled = all(compiled for _, compiled in parts)
        self._vel[0].inputs[2][:] = np.eye(n).ravel()
        self._allocate(pairs)

    def _build_herding(self, xs_v, xd_v, g, compile_mode) -> bool:
        """Pass 2: rows of sheep i for every zone and pen, from h(x_i) by autodiff."""
        n, m, n_zones, n_pens = self.n, self.m, self.nz, self.np_
        xi, fi, pair_q = ca.SX.sym('xi', 2), ca.SX.sym('fi', 2), ca.SX.sym('pair', 2 * n)
        F = ca.SX.sym('F', 2 * n)
        zp, pp = ca.SX.sym('zp', 3 * n_zones), ca.SX.sym('pp', 3 * n_pens)
        alpha, beta = ca.SX.sym('alpha'), ca.SX.sym('beta')
        hs = [ca.sumsqr(xi - zp[3 * z : 3 * z + 2]) - zp[3 * z + 2] ** 2 for z in range(n_zones)]
        hs += [pp[3 * z + 2] ** 2 - ca.sumsqr(xi - pp[3 * z : 3 * z + 2]) for z in range(n_pens)]
        self.n_herd = len(hs) * n
        if not hs:
            return False
        h = ca.vertcat(*hs)
        hd = ca.jtimes(h, xi, fi)  # dh/dx_i . f_i
        w = _flock_acceleration(xi, fi, xs_v, F, pair_q, xd_v, g)
        hdd0 = ca.jtimes(hd, xi, fi) + ca.jtimes(hd, fi, w)
        # d hd / d x_D = (d hd / d f_i)(d f_i / d x_D); only the dogs' term of f_i moves.
        push = _dog_push(xi, ca.reshape(xd_v, 2, m), g[2])
        A = -0.5 * ca.jacobian(hd, fi) @ ca.jacobian(push, xd_v)
        b = 0.5 * (hdd0 + alpha * hd + beta * h)
        rows = ca.Function(
            'flock_herd_rows',
            [xi, fi, pair_q, xs_v, F, xd_v, g, zp, pp, alpha, beta],
            [ca.densify(A.T), ca.densify(b), ca.densify(h), ca.densify(hd), ca.densify(hdd0)],
        )
        self._herd = self._mapped(
            rows.map('flock_herd_map', 'serial', n, [3, 4, 5, 6, 7, 8, 9, 10], []), compile_mode
        )
        # The pair quantities of pass 1 are read by pass 2 in place, not copied.
        self._herd[0].bind_input(2, self._vel[0].outputs[1])
        return True

    def _collision_rows(self, xd_v, collision_form: str, compile_mode):
        """Collision rows of sheep i against every dog (m rows, each one 2-wide block)."""
        m = self.m
        x_one, f_one = ca.SX.sym('x_one', 2), ca.SX.sym('f_one', 2)
        radius, gamma = ca.SX.sym('radius'), ca.SX.sym('gamma')
        xd_cols = ca.reshape(xd_v, 2, m)
        hc = ca.vertcat(
            *[
                collision_barrier(ca.sumsqr(x_one - xd_cols[:, k]), radius, collision_form)
                for k in range(m)
            ]
        )
        hc_d = ca.jtimes(hc, x_one, f_one)  # motion of the sheep only
        blocks = -0.5 * ca.vertcat(
            *[ca.jacobian(hc[k], xd_v[2 * k : 2 * k + 2]).T for k in range(m)]
        )
        col = ca.Function(
            'flock_collision_rows',
            [x_one, xd_v, f_one, radius, gamma],
            [blocks, 0.5 * (hc_d + gamma * hc), hc, hc_d],
        )
        return self._mapped(
            col.map('flock_collision_map', 'serial', self.n, [1, 3, 4], []), compile_mode
        )

    def _separation_rows(self, n_sep: int, compile_mode):
        """One dog-dog pair per call, mapped over every pair."""
        a_s, a_d = ca.SX.sym('a_s', 2), ca.SX.sym('a_d', 2)
        radius, gamma = ca.SX.sym('radius'), ca.SX.sym('gamma')
        hp = ca.sumsqr(a_s - a_d) - radius**2
        pair = ca.Function(
            'flock_pair_row',
            [a_s, a_d, radius, gamma],
            [-0.5 * ca.jacobian(hp, a_d).T, 0.5 * gamma * hp, hp],
        )
        return self._mapped(
            pair.map('flock_separation_map', 'serial', n_sep, [2, 3], []), compile_mode
        )

    def _allocate(self, pairs) -> None:
        """The row arrays, their layout, and the collision block's strided view."""
        n, m = self.n, self.m
        self.n_rows = self.n_herd + sum(c for _, c in pairs)
        self.A = np.zeros((self.n_rows, 2 * m))
        self.b = np.zeros(self.n_rows)
        self.h = np.zeros(self.n_rows)
        self.hd = np.zeros(self.n_rows)
        self.hdd0 = np.zeros(self.n_rows)
        slices, start = {}, 0
        for z in range(self.nz):
            slices[f'zone{z}'] = slice(start, start + n)
            start += n
        for z in range(self.np_):
            slices[f'pen{z}'] = slice(start, start + n)
            start += n
        for label, count in pairs:
            slices[label] = slice(start, start + count)
            start += count
        degree = np.r_[np.full(self.n_herd, 2), np.full(self.n_rows - self.n_herd, 1)]
        self.layout = RowLayout(degree.astype(int), degree == 2, slices)
        self._sep_pairs = np.triu_indices(m, 1)  # same order as DogDogSeparation
        col = self.layout.slices.get('collision', slice(0, 0))
        self._col_view = None
        if self.collision:
            # Row (i, k) of the collision block is non-zero only in dog k's two columns: a
            # strided view of those "diagonal" entries lets one copy fill every row.
            full = self.A[col].reshape(n, m, m, 2)
            s0, s1, s2, s3 = full.strides
            self._col_view = np.lib.stride_tricks.as_strided(
                full, shape=(n, m, 2), strides=(s0, s1 + s2, s3), writeable=True
            )

    @staticmethod
    def _mapped(fn: ca.Function, mode) -> tuple[BufferedFunction, bool]:
        compiled_fn, compiled = maybe_compile(fn, mode)
        return BufferedFunction(compiled_fn), compiled

    def evaluate(
        self, xs_flat: np.ndarray, xd_flat: np.ndarray, p: np.ndarray, layout_params: dict
    ) -> None:
        """Fill self.A, self.b, self.h (and hd, hdd0) for one state."""
        n, m = self.n, self.m
        vel = self._vel[0]
        vel.inputs[0][:] = xs_flat
        vel.inputs[1][:] = xd_flat
        vel.inputs[3][:] = p[:6]
        F = vel()[0]  # (2, n) column-major = [f1x, f1y, ...]
        self.velocities = F
        if self.n_herd:
            herd = self._herd[0]
            herd.inputs[0][:] = xs_flat  # x_i, mapped over the flock
            herd.inputs[1][:] = F  # f_i, mapped over the flock
            herd.inputs[3][:] = xs_flat
            herd.inputs[4][:] = F
            herd.inputs[5][:] = xd_flat
            herd.inputs[6][:] = p[:6]
            herd.inputs[7][:] = layout_params['zones']
            herd.inputs[8][:] = layout_params['pens']
            herd.inputs[9][0], herd.inputs[10][0] = p[6], p[7]
            at, b, h, hd, hdd = herd()
            k = self.nz + self.np_
            # map output: sheep-major (i, barrier); the controller wants barrier-major.
            self.A[: self.n_herd] = at.reshape(n, k, 2 * m).transpose(1, 0, 2).reshape(-1, 2 * m)
            for dst, src in ((self.b, b), (self.h, h), (self.hd, hd), (self.hdd0, hdd)):
                dst[: self.n_herd] = src.reshape(n, k).T.ravel()
        start = self.n_herd
        if 'collision' in self._pairs:
            fn = self._pairs['collision'][0]
            fn.inputs[0][:] = xs_flat  # mapped over sheep: row i*m + k
            fn.inputs[1][:] = xd_flat
            fn.inputs[2][:] = F
            fn.inputs[3][0], fn.inputs[4][0] = layout_params['collision'], p[8]
            blk, b, h, hd = fn()
            rows = slice(start, start + n * m)
            # Only the dog-k block of row (i, k) is non-zero; the zeros were set at construction.
            self._col_view[...] = blk.reshape(n, m, 2)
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


def _as_slice(index: np.ndarray):
    """A contiguous index array as a slice (a view, no gather each tick), else the array."""
    if index.size and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


class FlockRows:
    """PerSheepRows behind the row-builder interface of graph_rows.py, on bound buffers."""

    def __init__(
        self, flock: PerSheepRows, xs: np.ndarray, xd: np.ndarray, p: np.ndarray, layout_params
    ) -> None:
        self.flock, self._xs, self._xd, self._p = flock, xs, xd, p
        self._layout_params = layout_params
        self.rows, self.n_rows, self.compiled = flock.layout, flock.n_rows, flock.compiled
        collision = np.zeros(self.n_rows, dtype=bool)
        if 'collision' in self.rows.slices:
            collision[self.rows.slices['collision']] = True
        self._soft_index = _as_slice(np.flatnonzero(self.rows.soft))
        self._collision_index = _as_slice(np.flatnonzero(collision))

    def evaluate(self):
        fl = self.flock
        fl.evaluate(self._xs, self._xd, self._p, self._layout_params())
        # Finite velocities and b imply finite rows here.
        finite = math.isfinite(fl.velocities.sum()) and math.isfinite(fl.b.sum())
        soft_h, col_h = fl.h[self._soft_index], fl.h[self._collision_index]
        min_soft = float(soft_h.min()) if soft_h.size else math.inf
        min_collision = float(col_h.min()) if col_h.size else math.inf
        return fl.A, fl.b, fl.h, finite, min_soft, min_collision

    def values(self):
        self.evaluate()
        return self.flock.h, self.flock.hd, self.flock.hdd0
