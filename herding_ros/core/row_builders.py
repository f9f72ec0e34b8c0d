"""RowBuffers: the parameter and position buffers of a controller and its row builder.

The compiled row functions read three buffers in place: the sheep positions, the
dog positions and one parameter vector [sheep gains (6), alpha, beta, gamma, each
barrier's parameters, the capped model's speed].  This module lays that vector
out, writes the discs into it and picks the builder: one CasADi graph
(graph_rows.py) for small problems, mapped per-sheep functions (flock_rows.py)
above ``PER_SHEEP_ABOVE``.
"""

from __future__ import annotations

import math

import numpy as np

from herding_ros.core.barriers import Barrier
from herding_ros.core.flock_rows import FlockRows, PerSheepRows
from herding_ros.core.graph_rows import GraphRows
from herding_ros.core.limits import UNBOUNDED_SPEED
from herding_ros.core.model import COINCIDENT_DISTANCE, CoincidentAgentsError
from herding_ros.core.validation import check_points

#: Problems with n (n + m) above this use the per-sheep mapped row builder (flock_rows.py).
PER_SHEEP_ABOVE = 400

BUILDERS = ('auto', 'graph', 'per_sheep')


def labelled_barriers(ctrl) -> list[tuple[str, Barrier]]:
    """Every barrier of the controller with the label of its block of rows, in row order."""
    out = [(f'zone{i}', z) for i, z in enumerate(ctrl.zones)]
    out += [(f'pen{i}', z) for i, z in enumerate(ctrl.pens)]
    out += [(f'custom{i}', z) for i, z in enumerate(ctrl.custom)]
    if ctrl.collision_barrier is not None:
        out.append(('collision', ctrl.collision_barrier))
    if ctrl.walls is not None:
        out.append(('walls', ctrl.walls))
    if ctrl.separation_barrier is not None:
        out.append(('dog_separation', ctrl.separation_barrier))
    return out


def choose_builder(ctrl, builder: str) -> str:
    """'graph' or 'per_sheep' for this controller ('auto': by problem size)."""
    if builder not in BUILDERS:
        raise ValueError(f"builder must be 'auto', 'graph' or 'per_sheep', got {builder!r}")
    graph_only = bool(ctrl.custom or ctrl.walls or ctrl.capped_model)
    if builder == 'per_sheep' and graph_only:
        raise ValueError(
            "builder='per_sheep' handles zones, pens and collision rows of the "
            'unbounded model; custom barriers, walls and a capped model need the single graph'
        )
    if builder == 'auto':
        big = ctrl.n_sheep * (ctrl.n_sheep + ctrl.n_dogs) > PER_SHEEP_ABOVE
        return 'per_sheep' if big and not graph_only else 'graph'
    return builder


class RowBuffers:
    """The buffers the compiled rows read and the builder that reads them."""

    def __init__(self, ctrl, builder: str, compile_mode) -> None:
        self.ctrl = ctrl
        self.kind = choose_builder(ctrl, builder)
        labelled = labelled_barriers(ctrl)
        params = [b.parameters() for _, b in labelled]
        # The capped model's speed is the last parameter, after every barrier's.
        self.p = np.r_[np.zeros(9), *params, [UNBOUNDED_SPEED] if ctrl.capped_model else []]
        self.p[:6] = ctrl.model.gain_vector()
        offsets = np.cumsum([9] + [q.size for q in params])
        self.slices = {
            label: slice(int(a), int(b_))
            for (label, _), a, b_ in zip(labelled, offsets[:-1], offsets[1:])
        }
        # One validated copy of the positions per tick, none of the parameters.
        self.xs = np.zeros(2 * ctrl.n_sheep)
        self.xd = np.zeros(2 * ctrl.n_dogs)
        self.builder = self._builder(labelled, compile_mode)
        self.rows, self.n_rows = self.builder.rows, self.builder.n_rows
        self.compiled = self.builder.compiled

    def _builder(self, labelled, compile_mode):
        ctrl = self.ctrl
        if self.kind == 'graph':
            return GraphRows(
                ctrl.model,
                labelled,
                self.slices,
                self.xs,
                self.xd,
                self.p,
                compile_mode,
                capped=ctrl.capped_model,
            )
        form = ctrl.collision_barrier.form if ctrl.collision_barrier else 'squared'
        rows = PerSheepRows(
            ctrl.n_sheep,
            ctrl.n_dogs,
            len(ctrl.zones),
            len(ctrl.pens),
            ctrl.collision_barrier is not None,
            ctrl.separation_barrier is not None,
            compile_mode,
            collision_form=form,
        )
        return FlockRows(rows, self.xs, self.xd, self.p, self.layout_params)

    def write_discs(self) -> None:
        """Copy the controller's zones, pens and collision radius into the parameters."""
        ctrl = self.ctrl
        for label, barrier in labelled_barriers(ctrl):
            if label.startswith(('zone', 'pen')) or label == 'collision':
                self.p[self.slices[label]] = barrier.parameters()

    def layout_params(self) -> dict:
        """The per-sheep builder's view of the parameters (zones, pens, radii)."""
        p, sl, ctrl = self.p, self.slices, self.ctrl
        zones = [p[sl[f'zone{i}']] for i in range(len(ctrl.zones))]
        pens = [p[sl[f'pen{i}']] for i in range(len(ctrl.pens))]
        return {
            'zones': np.concatenate(zones) if zones else np.zeros(0),
            'pens': np.concatenate(pens) if pens else np.zeros(0),
            'collision': p[sl['collision']][0] if 'collision' in sl else 0.0,
            'dog_separation': p[sl['dog_separation']][0] if 'dog_separation' in sl else 0.0,
        }

    def write_positions(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray]:
        """Validated flat copies [x1, y1, x2, ...] of the positions (fast path for arrays)."""
        for out, value, name, count in (
            (self.xs, sheep_xy, 'sheep_xy', self.ctrl.n_sheep),
            (self.xd, dog_xy, 'dog_xy', self.ctrl.n_dogs),
        ):
            if (
                type(value) is np.ndarray
                and value.dtype == np.float64
                and value.shape == (count, 2)
            ):
                out[:] = value.reshape(-1)
                if not math.isfinite(out @ out):
                    check_points(name, value, count)  # raises, naming the bad row
            else:
                out[:] = check_points(name, value, count).reshape(-1)
        return self.xs, self.xd


def raise_coincident(ctrl, xs: np.ndarray, xd: np.ndarray) -> None:
    """Raise for a state whose rows are not finite, naming the coinciding agents."""
    ctrl.model.velocity(xs, xd)  # raises CoincidentAgentsError naming the pair
    if ctrl.separation_barrier is not None:
        dd = np.linalg.norm(xd[:, None] - xd[None], axis=-1) + np.eye(len(xd))
        if dd.min() < COINCIDENT_DISTANCE:
            raise CoincidentAgentsError('two dogs coincide')
    raise CoincidentAgentsError('barrier rows are not finite at this state')
