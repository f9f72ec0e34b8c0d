"""Dogs that decide for themselves: the ``distributed`` and ``allocated`` controller kinds.

Both run one small QP per dog on the rows of the centralized kind they stand for
(``team_controller``: the paper's rows and QP, or the practical controller's
nominal, speed octagon, slack and relaxation), and both keep each dog's own
collision rows, walls and speed limits exactly (core/team_qp.py's local rows).

* ``distributed``: the dogs agree on the coupled zone rows by ADMM
  (``SharingADMM``), ``team_iterations`` rounds per tick, each round one
  proposal per dog on the team network, warm-started from the last tick.  On a
  perfect network with enough rounds it is the centralized QP's answer.
* ``allocated``: each sheep belongs to one dog (``allocate``), which alone keeps
  its sheep out with its own QP: its sheep's rows with the teammates' last
  proposals taken as given, plus its own local rows.  With at least as many dogs
  as sheep each dog faces one sheep, the case the paper's one-dog-one-sheep
  theorem makes feasible.

Messages: a dog's proposal (its velocity for the next tick) is all it sends; every
dog sees every pose and so computes every row itself.  ``TeamNetwork`` models the
team's radio in simulation (latency, drops, rate, seeded); a ROS node feeds the
proposals it hears through ``hear``.
"""

from __future__ import annotations

import math

import numpy as np

from herding_ros.control.settings import TeamNetworkSettings
from herding_ros.core.qp import INF, BarrierQP
from herding_ros.core.result import ControlResult
from herding_ros.core.team_qp import FEASIBLE, SharingADMM, local_qp, split_rows
from herding_ros.core.team_rounds import own_rounds, shared_rounds

#: A new allocation replaces the current one only when it shortens the total dog-sheep
#: distance by more than this fraction: dogs do not swap sheep at every tick.
REALLOCATION_GAIN = 0.2

#: ADMM rounds per tick for each protected zone and pen ('auto' team_iterations): one
#: zone's rows agree in 20 rounds; with two zones 20 rounds lost 10 points against the
#: centralized QP on the speed-limited two-zones family and 40 matched it (docs/results).
ROUNDS_PER_ZONE = 20

#: The distributed dogs agree on each hard coupled row this far inside its bound (m/s on
#: the unit rows): converged rounds end with a residual below this, and a sheep the rows
#: hold on a zone's boundary (h decays to 0) would otherwise settle on either side of it
#: by that residual (a breach of 1e-15 m is a breach to the study).
AGREEMENT_MARGIN = FEASIBLE

#: The network that delivers every proposal at once (the settings' defaults).
PERFECT_NETWORK = TeamNetworkSettings()


class TeamNetwork:
    """Proposals between simulated dogs: delayed, dropped and rate-limited, seeded.

    ``send(k, t, u)`` puts dog k's proposal on the air at time t; ``view(k, t)`` is
    what dog k knows at time t: its own newest proposal and, for each teammate, the
    newest one delivered by then (None before any).
    """

    def __init__(self, n_dogs: int, settings: TeamNetworkSettings, seed: int = 0) -> None:
        self.settings = settings
        self.rng = np.random.default_rng([int(seed), 0x7EA])
        self.n = n_dogs
        self.in_flight: list[tuple[float, int, int, np.ndarray]] = []  # (arrival, to, from, u)
        self.known = [[None] * n_dogs for _ in range(n_dogs)]  # known[k][j]: (sent, u)
        self.last_sent = np.full(n_dogs, -math.inf)

    def send(self, k: int, t: float, u: np.ndarray) -> None:
        s = self.settings
        self.known[k][k] = (t, u.copy())
        if s.comm_rate is not None and t - self.last_sent[k] < 1.0 / s.comm_rate - 1e-12:
            return
        self.last_sent[k] = t
        for j in range(self.n):
            if j != k and not (s.comm_drop > 0 and self.rng.random() < s.comm_drop):
                self.in_flight.append((t + s.comm_latency, j, k, u.copy()))

    def view(self, k: int, t: float) -> list:
        arrived = [m for m in self.in_flight if m[0] <= t + 1e-12]
        self.in_flight = [m for m in self.in_flight if m[0] > t + 1e-12]
        for arrival, to, sender, u in arrived:
            held = self.known[to][sender]
            sent = arrival - self.settings.comm_latency
            if held is None or held[0] <= sent:
                self.known[to][sender] = (sent, u)
        return self.known[k]


def allocate(sheep_xy: np.ndarray, dog_xy: np.ndarray, current: np.ndarray | None) -> np.ndarray:
    """Dog of each sheep: nearest pairs first, at most ceil(n / m) sheep per dog.

    With n <= m every sheep gets its own dog; with more sheep than dogs each dog gets
    a group.  The current allocation is kept unless the new one shortens the total
    dog-sheep distance by more than REALLOCATION_GAIN.
    """
    n, m = len(sheep_xy), len(dog_xy)
    cost = np.linalg.norm(sheep_xy[:, None, :] - dog_xy[None, :, :], axis=-1)
    capacity = np.full(m, -(-n // m))
    out = np.full(n, -1)
    for flat in np.argsort(cost, axis=None, kind='stable'):
        i, k = divmod(int(flat), m)
        if out[i] < 0 and capacity[k] > 0:
            out[i], capacity[k] = k, capacity[k] - 1
    if current is not None and len(current) == n:
        total = cost[np.arange(n), out].sum()
        if total >= (1.0 - REALLOCATION_GAIN) * cost[np.arange(n), current].sum():
            return current
    return out


class TeamPolicy:
    """What both team kinds share: the base kind's rows and nominal, the members this
    process runs (``members``: all dogs in simulation, one per ROS process) and the
    teammates' proposals (from ``network`` in simulation, ``hear`` over ROS)."""

    modifiers: tuple = ()

    def __init__(
        self,
        base,
        controller,
        iterations: int,
        control_rate: float,
        members=None,
        tolerance: float = 0.0,
    ):
        self.base, self.controller = base, controller
        self.modifiers = base.modifiers
        self.iterations = int(iterations)
        self.tolerance = float(tolerance)  # residuals that end a tick's rounds early (0: never)
        self.dt = 1.0 / float(control_rate)
        m = controller.n_dogs
        self.members = list(range(m)) if members is None else [int(k) for k in members]
        self.network: TeamNetwork | None = None
        self.heard = np.zeros((m, 2))  # teammates' proposals a node has heard
        self.lost: set[int] = set()  # teammates a node has stopped hearing
        self._ticks = 0
        split = np.zeros(0, bool)
        if 'dog_separation' in controller.rows.slices:
            split = np.zeros(controller.n_rows, bool)
            split[controller.rows.slices['dog_separation']] = True
        self._split = split
        self._marked: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def seen_by(self, k: int, t: float, view: np.ndarray, own: np.ndarray) -> np.ndarray:
        """``view`` (m, 2) with what dog k knows at time t written in: in simulation the
        newest proposal of each teammate the network delivered to k, its own from ``own``;
        over ROS the heard proposals of the other processes' dogs (zero for lost ones) and
        this process's own."""
        if self.network is not None:
            for j, held in enumerate(self.network.view(k, t)):
                if held is not None:
                    view[j] = held[1]
            view[k] = own[k]
            return view
        others = [j for j in range(len(view)) if j not in self.members]
        view[others] = self.heard[others]
        view[sorted(self.lost)] = 0.0
        view[self.members] = own[self.members]
        return view

    def hear(self, k: int, u) -> None:
        """A teammate's proposal from outside (a ROS message)."""
        self.heard[k] = np.asarray(u, float).reshape(2)

    def team_rows(self, sheep_xy, dog_xy):
        ctrl = self.controller
        tick, A, b = ctrl.qp_rows(sheep_xy, dog_xy, self.base.nominal(sheep_xy, dog_xy))
        return (tick, A, b, *self._marks(len(b)))

    def _marks(self, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
        """Slack price (0: hard) and split mark of each of a tick's n_rows rows (the
        controller's rows, then the modifiers' extra rows: hard, not split); read-only,
        kept per row count (they depend on nothing else)."""
        if n_rows not in self._marked:
            ctrl = self.controller
            soft = np.zeros(n_rows, bool)
            soft[: ctrl.n_rows] = ctrl.rows.soft
            price = np.where(soft, ctrl.qp_settings.slack_penalty or 0.0, 0.0)
            split = np.zeros(n_rows, bool)
            split[: len(self._split)] = self._split
            price.setflags(write=False)
            split.setflags(write=False)
            self._marked[n_rows] = (price, split)
        return self._marked[n_rows]

    def _result(self, tick, u: np.ndarray, status: str, violation: float, rounds: int):
        if not np.isfinite(u).all():  # overflowed rows: no command rather than a wild one
            u, status = np.zeros_like(u), 'non_finite'
        ok = status in ('solved', 'relaxed')
        # A dog whose own rows cannot all hold stops (its entry is zero) unless its base
        # relaxes them; its teammates keep their commands: one stranded dog must not stop
        # the team.
        return ControlResult(
            u=u,
            status=status,
            ok=ok,
            min_barrier=self.controller._min_soft,
            min_collision_barrier=tick.min_collision,
            max_violation=violation,
            solver_called=True,
            iterations=rounds,
            fallback=not ok,
            collision_gain=tick.collision_gain,
        )


class DistributedPolicy(TeamPolicy):
    """The team's ADMM: each member proposes, the proposals cross the network, each
    member agrees on its own copy; ``iterations`` rounds per tick."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.copies: dict[int, SharingADMM] = {}

    def __call__(self, sheep_xy, dog_xy) -> ControlResult:
        t0 = self._ticks * self.dt
        self._ticks += 1
        tick, A, b, price, split = self.team_rows(sheep_xy, dog_xy)
        box = self.controller.velocity_box
        m = self.controller.n_dogs
        rows = split_rows(A, b, price, m, split, box, tick.u_nominal, AGREEMENT_MARGIN)
        for k in self.members:
            if k not in self.copies or len(self.copies[k].zbar) != len(rows.b):
                relax = self.controller.qp_settings.relax_penalty
                self.copies[k] = SharingADMM(k, self.controller.n_dogs, len(rows.b), relax)
        # A perfect network among every dog: each copy gets the same proposals, so every
        # copy stays the first one's (one sharing step per round instead of m).
        same = self.network is not None and self.network.settings == PERFECT_NETWORK
        same = same and len(self.members) == self.controller.n_dogs
        if same and rows.hold_at(rows.nominal):
            # The nominal keeps every row: it is the optimum (the centralized QP's too),
            # where the rounds would converge.  Only on a perfect network: where proposals
            # arrive late (a lossy network, ROS) the rounds run on what each dog heard, and
            # skipping them there measured worse (docs/results/team.md).
            first = self.copies[self.members[0]]
            first.settle(rows, rows.nominal)
            for k in self.members[1:]:
                self.copies[k].follow(first)
            return self._result(tick, rows.nominal.copy(), 'solved', 0.0, 0)
        own = np.zeros((self.controller.n_dogs, 2))
        failed = False
        relaxations = sum(self.copies[k].relaxations for k in self.members)
        if same:
            own, failed = self._shared_rounds(rows)
        else:
            failed = self._rounds(rows, t0, own)
        u = own.copy() if same else self._view(self.members[0], t0, own)
        u[self.members] = own[self.members]
        relaxed = sum(self.copies[k].relaxations for k in self.members) > relaxations
        status = 'infeasible' if failed else 'relaxed' if relaxed else 'solved'
        return self._result(tick, u, status, rows.violation(u), self.iterations)

    def _shared_rounds(self, rows) -> tuple[np.ndarray, bool]:
        """The tick's rounds on one copy that every dog follows after them; (proposals,
        whether a dog's local rows failed).  Compiled as the controller was asked to be."""
        first = self.copies[self.members[0]]
        mode = self.controller.compile_mode
        own, failed = shared_rounds(first, rows, self.iterations, self.tolerance, mode)
        for k in self.members[1:]:
            self.copies[k].follow(first)
        return own, failed

    def _rounds(self, rows, t0: float, own: np.ndarray) -> bool:
        """The tick's rounds, each member on its own copy with what reached it (``own``
        filled with the members' proposals); whether a member's local rows failed.

        A process running one dog over ROS hears its teammates between ticks, so their
        proposals are held through the tick: its rounds are compiled (``own_rounds``) up
        to one whose local QP they leave to numpy; after that round compiled again,
        until a call does none (the rest of the tick in numpy)."""
        failed, r = False, 0
        compiled = self.network is None and len(self.members) == 1
        while r < self.iterations:
            if compiled:
                k = self.members[0]
                view = self._view(k, t0, own)
                mode = self.controller.compile_mode
                done, stranded = own_rounds(self.copies[k], rows, self.iterations - r, view, mode)
                r, compiled, failed = r + done, done > 0, failed or stranded
                own[k] = self.copies[k].proposals[k]
                if r == self.iterations:
                    break
            t = t0 + r * self.dt / self.iterations
            for k in self.members:
                u_k = self.copies[k].propose(rows)
                failed |= u_k is None
                own[k] = 0.0 if u_k is None else u_k
                if self.network is not None:
                    self.network.send(k, t, own[k])
            for k in self.members:
                self.copies[k].agree(rows, self._view(k, t, own))
            r += 1
        return failed

    def _view(self, k: int, t: float, own: np.ndarray) -> np.ndarray:
        """Dog k's view of every proposal: its own, its teammates' as it knows them."""
        view = self.copies[k].proposals.copy() if k in self.copies else np.zeros_like(own)
        return self.seen_by(k, t, view, own)


class AllocatedPolicy(TeamPolicy):
    """Each member keeps its own sheep out with its own QP (see the module docstring)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.allocation: np.ndarray | None = None
        self.last = np.zeros((self.controller.n_dogs, 2))

    def _sheep_rows(self, n_rows: int) -> np.ndarray:
        """Sheep index of each row of a zone, pen or custom block; -1 for other rows."""
        ctrl, out = self.controller, np.full(n_rows, -1)
        for label, sl in ctrl.rows.slices.items():
            if label.startswith(('zone', 'pen', 'custom')):
                out[sl] = np.arange(sl.stop - sl.start) % ctrl.n_sheep
        return out

    def __call__(self, sheep_xy, dog_xy) -> ControlResult:
        t = self._ticks * self.dt
        self._ticks += 1
        sheep, dogs = np.asarray(sheep_xy, float), np.asarray(dog_xy, float)
        self.allocation = allocate(sheep, dogs, self.allocation)
        tick, A, b, price, split = self.team_rows(sheep, dogs)
        m = self.controller.n_dogs
        owner = self._sheep_rows(len(b))
        u, status = self.seen_by(self.members[0], t, self.last.copy(), self.last), 'solved'
        touched = np.abs(A).reshape(len(b), m, 2).max(axis=2) > 0
        for k in self.members:
            mine = (owner < 0) | (self.allocation[np.maximum(owner, 0)] == k)
            # The teammates' last proposals as dog k knows them (zero before any).
            others = self.seen_by(k, t, np.zeros_like(self.last), self.last)
            others[k] = 0.0
            b_k = np.where(mine, b - A @ others.reshape(-1), INF)
            # A shared safety row: this dog's share of b, whatever the teammates do.
            b_k = np.where(split, b / np.maximum(touched.sum(axis=1), 1), b_k)
            b_k = np.where(touched[:, k], b_k, INF)  # rows without this dog are its teammates'
            u_k = self._solve_own(A[:, 2 * k : 2 * k + 2], b_k, price, tick.u_nominal, k)
            if u_k is None:
                u_k, status = np.zeros(2), 'infeasible'
            u[k] = u_k
        self.last = u.copy()
        if self.network is not None:
            for k in self.members:
                self.network.send(k, t, u[k])
        full = np.where(np.isfinite(b), A @ u.reshape(-1) - b, -np.inf)
        hard = (price == 0) & (b < INF / 2)
        violation = float(max(full[hard].max(initial=0.0), 0.0))
        return self._result(tick, u, status, violation, 1)

    def _solve_own(self, cols, b_k, price, u_nominal, k) -> np.ndarray | None:
        """Dog k's QP over its own velocity: min |u - n_k|^2 over its rows (soft ones at
        their slack price, as the centralized QP prices them)."""
        ctrl = self.controller
        nominal = None if u_nominal is None else u_nominal.reshape(-1, 2)[k]
        soft = price > 0
        if not soft.any() and ctrl.qp_settings.relax_penalty is None:
            keep = b_k < INF / 2
            G, h = cols[keep], b_k[keep]
            box = ctrl.velocity_box
            if box is not None:
                G, h = np.vstack([G, np.eye(2), -np.eye(2)]), np.r_[h, np.full(4, box)]
            n_k = np.zeros(2) if nominal is None else nominal
            if box is not None:
                n_k = np.clip(n_k, -box, box)
            norms = np.maximum(np.linalg.norm(G, axis=1), 1e-300)
            return local_qp(2.0 * np.eye(2), 2.0 * n_k, G / norms[:, None], h / norms)
        qp = BarrierQP(2, soft, ctrl.qp_settings.slack_penalty, ctrl.velocity_box)
        out = qp.solve(cols, b_k, nominal)
        if out.status != 'solved' and ctrl.qp_settings.relax_penalty is not None:
            relax = np.where(soft, price, ctrl.qp_settings.relax_penalty)
            out = BarrierQP(2, np.ones(len(b_k), bool), relax, ctrl.velocity_box).solve(
                cols, b_k, nominal
            )
        return out.u if out.status == 'solved' else None
