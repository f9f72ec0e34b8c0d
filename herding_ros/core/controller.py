"""HerdingController: the paper's CBF-QP (rows from h, the QP, the safe fallback).

One controller object serves one problem size (n sheep, m dogs, its barriers):
the CasADi graph is built and compiled in the constructor, and every number that
may change between runs or ticks (gains, goal, p1, p2, gamma, zone centres and
radii) is a symbolic parameter, so ``set_gains`` never rebuilds anything.  What
goes beyond the paper's rows is an ordered list of row modifiers
(core/row_modifiers.py) that a run is given with ``use``.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from herding_ros.core.barriers import (
    ArenaWalls,
    Barrier,
    DogDogSeparation,
    DogSheepCollision,
    Pen,
    ProtectedZone,
)
from herding_ros.core.controller_settings import Gains, QPSettings, RowSet, grouped
from herding_ros.core.limits import compiled_cap
from herding_ros.core.model import SheepModel
from herding_ros.core.qp import INF, BarrierQP
from herding_ros.core.result import ControlResult
from herding_ros.core.row_builders import RowBuffers, raise_coincident
from herding_ros.core.row_modifiers import (
    RecoveryRows,
    RowModifier,
    SpeedOctagon,
    Tick,
    shift_collision_gain,
)
from herding_ros.core.validation import check_positive


def _typed(item, kind, what):
    if not isinstance(item, kind):
        raise TypeError(f'{what} must hold {kind.__name__} objects, got {type(item).__name__}')
    return item


class HerdingController:
    """CBF-QP dog controller of the paper, ``dog_control`` / ``dog_control_with_col``.

    ``modifiers`` (default: recovery only) is the ordered list of row modifiers of
    the run; ``use`` gives a new run its own list.  ``HerdingController.of`` takes
    the same settings as flat keywords.
    """

    def __init__(
        self,
        model: SheepModel,
        n_sheep: int,
        n_dogs: int,
        rows: RowSet = RowSet(),
        gains: Gains = Gains(),
        qp: QPSettings = QPSettings(),
        modifiers: Sequence[RowModifier] | None = None,
        compile: str | bool = 'auto',
    ) -> None:
        if not isinstance(model, SheepModel):
            raise TypeError(f'model must be a SheepModel, got {type(model).__name__}')
        for name, count in (('n_sheep', n_sheep), ('n_dogs', n_dogs)):
            if int(count) != count or count < 1:
                raise ValueError(f'{name} must be a positive integer, got {count!r}')
        self.model, self.n_sheep, self.n_dogs = model, int(n_sheep), int(n_dogs)
        self.zones = [_typed(z, ProtectedZone, 'zones') for z in rows.zones]
        self.pens = [_typed(z, Pen, 'pens') for z in rows.pens]
        self.custom = [_typed(z, Barrier, 'barriers') for z in rows.barriers]
        self.walls = None if rows.walls is None else _typed(rows.walls, ArenaWalls, 'walls')
        self.capped_model = bool(rows.capped_model)
        self._sheep_max_speed: float | None = None
        radius = model.r_s if rows.collision_radius is None else rows.collision_radius
        self.collision_barrier = (
            DogSheepCollision(radius, rows.collision_form) if rows.collision else None
        )
        self.separation_barrier = (
            None if rows.dog_separation is None else DogDogSeparation(rows.dog_separation)
        )
        self.qp_settings = qp
        self.octagon = None if qp.dog_max_speed is None else SpeedOctagon(qp.dog_max_speed)
        self.buffers = RowBuffers(self, rows.builder, compile)
        self.rows, self.n_rows = self.buffers.rows, self.buffers.n_rows
        self.compiled = self.buffers.compiled
        self.compile_mode = compile  # what a team kind's compiled rounds follow
        beyond = [
            self.rows.slices[k].start for k in ('walls', 'dog_separation') if k in self.rows.slices
        ]
        self.n_paper_rows = min(beyond, default=self.n_rows)  # rows the paper prints
        self._build_qp()
        self.set_gains(gains.p1, gains.p2, gains.gamma)
        self.use((RecoveryRows(),) if modifiers is None else modifiers)

    @classmethod
    def of(cls, model: SheepModel, n_sheep: int, n_dogs: int, **settings) -> 'HerdingController':
        """The controller from flat keywords: each name goes to the group that has it
        (RowSet, Gains, QPSettings), plus ``modifiers`` and ``compile``."""
        passed = {k: settings.pop(k) for k in ('modifiers', 'compile') if k in settings}
        return cls(model, n_sheep, n_dogs, *grouped(settings), **passed)

    def _build_qp(self) -> None:
        """The QP sees the barrier rows, then the octagon's constant rows (always hard)."""
        m, qp = self.n_dogs, self.qp_settings
        speed_A, speed_b = (
            self.octagon.rows(m) if self.octagon else (np.zeros((0, 2 * m)), np.zeros(0))
        )
        box = qp.velocity_box
        if self.octagon is not None:
            box = self.octagon.box if box is None else min(box, self.octagon.box)
        self.velocity_box = box
        k = len(speed_b)
        self._A_qp = np.zeros((self.n_rows + k, 2 * m))
        self._b_qp = np.zeros(self.n_rows + k)
        self._A_qp[self.n_rows :], self._b_qp[self.n_rows :] = speed_A, speed_b
        soft = np.r_[self.rows.soft, np.zeros(k, dtype=bool)]
        self._qp = BarrierQP(2 * m, soft, qp.slack_penalty, box)
        self._relaxed_qp = None
        if qp.relax_penalty is not None:
            prices = np.where(
                self.rows.soft, qp.slack_penalty or qp.relax_penalty, qp.relax_penalty
            )
            relax = np.r_[np.ones(self.n_rows, dtype=bool), np.zeros(k, dtype=bool)]
            self._relaxed_qp = BarrierQP(2 * m, relax, np.r_[prices, np.zeros(k)], box)

    # -- the run's settings ------------------------------------------------------
    def use(self, modifiers: Sequence[RowModifier]) -> None:
        """Start a run with these row modifiers, applied in this order (each reset)."""
        self.modifiers = [_typed(x, RowModifier, 'modifiers') for x in modifiers]
        for x in self.modifiers:
            x.reset()
        self.reset()

    def find(self, kind: type) -> RowModifier | None:
        """The run's modifier of this class, if it has one."""
        return next((x for x in self.modifiers if isinstance(x, kind)), None)

    def set_gains(
        self, p1: float | None = None, p2: float | None = None, gamma: float | None = None
    ) -> None:
        """Change p1, p2 (alpha = p1 + p2, beta = p1 * p2) or gamma without rebuilding."""
        self.p1 = check_positive('p1', p1) if p1 is not None else self.p1
        self.p2 = check_positive('p2', p2) if p2 is not None else self.p2
        self.gamma = check_positive('gamma', gamma) if gamma is not None else self.gamma
        self.buffers.p[6:9] = (self.p1 + self.p2, self.p1 * self.p2, self.gamma)

    def set_model(self, model: SheepModel) -> None:
        """Change the sheep gains or goal (same problem size) without rebuilding."""
        self.model = _typed(model, SheepModel, 'model')
        self.buffers.p[:6] = model.gain_vector()

    def set_zones(
        self, zones: Sequence[ProtectedZone] | None = None, pens: Sequence[Pen] | None = None
    ) -> None:
        """Move or resize the keep-out zones and pens (same counts) without rebuilding:
        one controller serves every run of a Monte Carlo cell whatever its geometry."""
        for label, new, old in (('zones', zones, self.zones), ('pens', pens, self.pens)):
            if new is None:
                continue
            new = [_typed(z, ProtectedZone if label == 'zones' else Pen, label) for z in new]
            if len(new) != len(old):
                raise ValueError(
                    f'this controller was built for {len(old)} {label}, got {len(new)}'
                )
            old[:] = new
        self.buffers.write_discs()

    @property
    def sheep_max_speed(self) -> float | None:
        """A sheep robot's top speed (None: unbounded, the paper's sheep): the body rows
        credit a sheep's closing motion at most at it, a ``capped_model`` saturates at it."""
        return self._sheep_max_speed

    @sheep_max_speed.setter
    def sheep_max_speed(self, value: float | None) -> None:
        self._sheep_max_speed = None if value is None else check_positive('sheep_max_speed', value)
        if self.capped_model:
            self.buffers.p[-1] = compiled_cap(self._sheep_max_speed)

    def set_collision_radius(self, radius: float) -> None:
        """Change the dog-sheep collision radius (collision rows on) without rebuilding."""
        if self.collision_barrier is None:
            raise ValueError('this controller has no collision rows')
        self.collision_barrier = DogSheepCollision(
            check_positive('collision radius', radius), self.collision_barrier.form
        )
        self.buffers.write_discs()

    def reset(self) -> None:
        """Forget warm-start state, e.g. between Monte Carlo runs."""
        self._qp.reset()
        if self._relaxed_qp is not None:
            self._relaxed_qp.reset()

    # -- evaluation --------------------------------------------------------------
    def _evaluate(self, sheep_xy, dog_xy, u_nom=None, qp: bool = False) -> Tick:
        """Rows for one state with the modifiers of that stage; the arrays are the
        builder's and are overwritten by the next call."""
        xs, xd = self.buffers.write_positions(sheep_xy, dog_xy)
        A, b, h, finite, self._min_soft, min_collision = self.buffers.builder.evaluate()
        if not finite:
            raise_coincident(self, xs.reshape(-1, 2), xd.reshape(-1, 2))
        tick = Tick(
            self, A, b, h, xs.reshape(-1, 2), xd.reshape(-1, 2), u_nom, min_collision, self.gamma
        )
        for x in self.modifiers:
            if qp or not x.qp_only:
                x.apply(tick)
        return tick

    def constraints(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray]:
        """The paper's rows A u <= b (zone blocks, then ``allcol``), as fresh arrays."""
        tick = self._evaluate(sheep_xy, dog_xy)
        k = self.n_paper_rows
        return tick.A[:k].copy(), tick.b[:k].copy()

    def all_constraints(
        self, sheep_xy, dog_xy, collision_gain: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every row the QP sees, dog-dog rows included (no box or slack), the
        collision rows at ``collision_gain`` if given (a ``ControlResult``'s)."""
        tick = self._evaluate(sheep_xy, dog_xy)
        b = tick.b.copy()
        if collision_gain is not None and self.collision_barrier is not None:
            shift_collision_gain(self, b, tick.h, collision_gain)
        return tick.A.copy(), b

    def barrier_values(self, sheep_xy, dog_xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """h, hd and hdd (dogs at rest) for every row, e.g. for the p1/p2 conditions."""
        self.buffers.write_positions(sheep_xy, dog_xy)
        return tuple(out.copy() for out in self.buffers.builder.values())  # reads the buffers

    def _relaxed(self, A, b, u_nom, failed):
        """The ``relax_penalty`` fallbacks, in order; (outcome, status).

        1. every row soft (hard rows at relax_penalty): status 'relaxed';
        2. if that fails too, the herding rows left out, collision and speed rows
           kept (soft at relax_penalty): status 'collision_only'.  Dogs far behind
           a lost flock make the herding slacks enormous and the QP ill-posed;
           without this stage they would stand still for the rest of the run.
        """
        relaxed = self._relaxed_qp.solve(A, b, u_nom)
        if relaxed.status == 'solved':
            return relaxed, 'relaxed'
        b_clear = b.copy()
        b_clear[: self.n_rows][self.rows.soft] = INF
        clear = self._relaxed_qp.solve(A, b_clear, u_nom)
        if clear.status == 'solved':
            return clear, 'collision_only'
        return failed, failed.status

    def _nominal(self, u_nominal) -> np.ndarray | None:
        if u_nominal is None:
            return None
        u_nom = np.asarray(u_nominal, dtype=float).reshape(-1)
        if u_nom.size != 2 * self.n_dogs or not np.isfinite(u_nom).all():
            raise ValueError(f'u_nominal must be {self.n_dogs} finite [vx, vy] rows')
        return u_nom

    def qp_rows(self, sheep_xy, dog_xy, u_nominal=None) -> tuple[Tick, np.ndarray, np.ndarray]:
        """(tick, A, b): every row the QP holds this tick, the octagon's last (views,
        overwritten by the next call); ``tick`` carries h and the nominal."""
        tick = self._evaluate(sheep_xy, dog_xy, self._nominal(u_nominal), qp=True)
        A, b = tick.A, tick.b
        if self.octagon is not None:
            self._A_qp[: self.n_rows], self._b_qp[: self.n_rows] = A, b
            A, b = self._A_qp, self._b_qp
        return tick, A, b

    def solve(self, sheep_xy, dog_xy, u_nominal=None) -> ControlResult:
        """One control tick: rows, QP, fallback.  Never returns a non-finite ``u``."""
        t0 = time.perf_counter()
        tick, A, b = self.qp_rows(sheep_xy, dog_xy, u_nominal)
        u_nom = tick.u_nominal
        out = self._qp.solve(A, b, u_nom)
        status = out.status
        if status != 'solved' and self._relaxed_qp is not None:
            out, status = self._relaxed(A, b, u_nom, out)
        ok = status in ('solved', 'relaxed', 'collision_only')
        u = out.u if ok else np.zeros(2 * self.n_dogs)
        checked = out.solver_called or status in ('relaxed', 'collision_only')
        return ControlResult(
            u=u.reshape(self.n_dogs, 2),
            status=status,
            ok=ok,
            solve_time=time.perf_counter() - t0,
            min_barrier=self._min_soft,
            min_collision_barrier=tick.min_collision,
            max_slack=float(out.slack.max()) if ok and out.slack.size else 0.0,
            max_violation=self._qp.max_violation(A, b, u) if checked else 0.0,
            solver_called=out.solver_called,
            iterations=out.iterations,
            fallback=not ok,
            collision_gain=tick.collision_gain,
        )
