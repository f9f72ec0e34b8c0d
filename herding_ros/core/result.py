"""ControlResult: what every controller kind returns for one control tick."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: What a controller returns when no certified command exists this tick: dogs stop.
#: Zero is finite, inside every speed limit, and what peers (Robotarium) do.
FALLBACK = 'zero velocity'


@dataclass
class ControlResult:
    """One control tick: dog velocities and what the solver said about them.

    ``u`` (m, 2) is always finite.  ``ok`` is False when the QP gave no certified
    answer; then ``u`` is the fallback (zeros; a team kind zeroes only the dogs whose own
    rows cannot hold, control/team.py) and ``status`` says why.  Status
    ``'relaxed'`` (only with ``relax_penalty``): the hard rows could not all hold,
    ``u`` is the optimum with them softened and ``max_violation`` says by how much;
    ``'collision_only'``: even that failed, and ``u`` heeds only the collision and
    speed rows.

    It is the one per-tick result of every controller kind: a policy without a QP
    (parked, an open-loop plan) returns it with only ``u`` and ``status`` set; the
    predictive controller adds ``plan_status``.
    """

    u: np.ndarray
    status: str = 'solved'
    ok: bool = True
    solve_time: float = 0.0
    min_barrier: float = math.inf
    min_collision_barrier: float = math.inf
    max_slack: float = 0.0
    max_violation: float = 0.0
    solver_called: bool = False
    iterations: int = 0
    fallback: bool = False
    #: A planning controller's word on this tick's plan ('planned', 'plan_timeout':
    #: the budget ran out and the previous plan's next step was used, 'plan_failed').
    plan_status: str = ''
    #: The collision rows' gain this tick (gamma unless a CollisionGainWindow chose one).
    collision_gain: float = math.nan
    extras: dict = field(default_factory=dict)
