"""Robot bodies that touch: discs that never overlap and never pass a wall, contacts counted.

Every robot is a disc of ``radius`` at its centre.  After each physics sub-step
``Bodies.resolve`` moves the centres so that no two discs overlap and none crosses
the table's edge: overlapping pairs are pushed apart along the line between their
centres, each by half the overlap (equal masses), then the walls clamp, repeated
until nothing overlaps.  Driven robots therefore push each other, two robots
driven head-on stall against each other, and a robot driven into a wall slides
along it (its motion along the wall is kept, across it removed).

Why a projection and not a physics engine: the robots are kinematic (their wheels
set their velocity; nothing here has inertia worth simulating), contacts are rare
and involve a handful of bodies, and a projection gives exactly "no overlap" after
every sub-step, deterministically.  ``benchmarks/contact_solver.py`` measures it
against pymunk (Chipmunk2D) on the same pushes: see docs/results/arena.md.

A contact is counted once per pair each time the pair comes into touch (a pair
that stays pressed together is one contact); a wall contact once per robot each
time it reaches a wall.
"""

from __future__ import annotations

import numpy as np

#: Two bodies closer than 2 radius + this (m) are touching; also the solver's tolerance.
TOUCH = 1e-9
#: Passes of pair pushes and wall clamps per sub-step.  A jam they do not untangle (a
#: pile driven into a corner) stalls instead: its bodies keep their last positions.
MAX_PASSES = 50


class Bodies:
    """Discs of ``radius`` for ``count`` robots inside ``bounds`` (or an open plane)."""

    def __init__(self, count: int, radius: float, bounds=None) -> None:
        self.count, self.radius = int(count), float(radius)
        self.bounds = None if bounds is None else tuple(float(b) for b in bounds)
        self.reach = 2.0 * self.radius
        self._i, self._j = np.triu_indices(self.count, 1)  # every pair once
        self.pair_events = np.zeros(len(self._i), dtype=int)  # contacts per pair
        self.wall_events = np.zeros(self.count, dtype=int)
        self._touching = np.zeros(len(self._i), dtype=bool)
        self._at_wall = np.zeros(self.count, dtype=bool)
        self._last: np.ndarray | None = None  # the last resolved centres (no overlap)
        self._pairs = list(zip(self._i.tolist(), self._j.tolist()))
        self._idle: bool | None = None  # nothing touched at the last call
        if self.bounds is None:
            self._lo = np.full(2, -np.inf)
            self._hi = np.full(2, np.inf)
        else:
            xmin, xmax, ymin, ymax = self.bounds
            self._lo = np.array([xmin + self.radius, ymin + self.radius])
            self._hi = np.array([xmax - self.radius, ymax - self.radius])

    def check_apart(self, centres: np.ndarray, names: list[str]) -> None:
        """Raise a ValueError naming the first two bodies that overlap, or a body that is
        not inside the walls: a run must not start in a state the physics forbids."""
        centres = np.asarray(centres, dtype=float)
        d = self._distances(centres)
        bad = np.flatnonzero(d < self.reach - 1e-6)
        if len(bad):
            i, j = self._i[bad[0]], self._j[bad[0]]
            raise ValueError(
                f'{names[i]} and {names[j]} start {d[bad[0]]:.3f} m apart: their '
                f'bodies (radius {self.radius:g} m) overlap'
            )
        out = np.flatnonzero(((centres < self._lo - 1e-6) | (centres > self._hi + 1e-6)).any(1))
        if len(out):
            x, y = centres[out[0]]
            raise ValueError(
                f'{names[out[0]]} starts at ({x:.3f}, {y:.3f}): its body '
                f'is not inside the arena {list(self.bounds)}'
            )

    def _distances(self, centres: np.ndarray) -> np.ndarray:
        delta = centres[self._i] - centres[self._j]
        return np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)

    def _all_clear(self, centres: np.ndarray) -> bool:
        """No body near another or a wall, and none was at the last call: nothing to do.
        Plain floats: for the handful of robots on a table this costs a few
        microseconds, where the array path costs a hundred (and runs every sub-step)."""
        if self._idle is False:
            return False
        pts = centres.tolist()
        (xlo, ylo), (xhi, yhi) = self._lo.tolist(), self._hi.tolist()
        near = self.reach + TOUCH
        for x, y in pts:
            if not (xlo + TOUCH < x < xhi - TOUCH and ylo + TOUCH < y < yhi - TOUCH):
                return False
        for i, j in self._pairs:
            (xi, yi), (xj, yj) = pts[i], pts[j]
            if (
                abs(xi - xj) < near
                and abs(yi - yj) < near
                and (xi - xj) ** 2 + (yi - yj) ** 2 < near * near
            ):
                return False
        return True

    def resolve(self, centres: np.ndarray) -> None:
        """Move ``centres`` (count, 2; in place) until no bodies overlap or cross a wall."""
        if self.count == 0 or self._all_clear(centres):
            self._last = None if self.count == 0 else centres.copy()
            return
        reach = self.reach
        wall = self._clamp(centres)  # first: the walls can close a gap
        dist = self._distances(centres)
        close = dist < reach
        if close.any():
            for _ in range(MAX_PASSES):
                pairs = np.flatnonzero(dist < reach - TOUCH)
                if not len(pairs):
                    break
                for k in pairs:
                    self._push(centres, self._i[k], self._j[k], reach)
                wall |= self._clamp(centres)
                dist = self._distances(centres)
                close |= dist < reach + TOUCH
            if self._last is not None and (dist < reach - TOUCH).any():
                dist = self._stall(centres, reach)
        if not (dist < reach - TOUCH).any():
            self._last = centres.copy()
        touching = close | (dist < reach + TOUCH)
        self.pair_events += touching & ~self._touching
        self._touching = touching
        at_wall = wall | ((centres <= self._lo + TOUCH) | (centres >= self._hi - TOUCH)).any(1)
        self.wall_events += at_wall & ~self._at_wall
        self._at_wall = at_wall
        self._idle = not (touching.any() or at_wall.any())

    def _stall(self, centres: np.ndarray, reach: float) -> np.ndarray:
        """Bodies the passes could not part go back to their last positions, and any body
        they then overlap too, until nothing overlaps (the last positions did not):
        a jammed pile stalls.  Returns the new distances."""
        while True:
            dist = self._distances(centres)
            bad = np.flatnonzero(dist < reach - TOUCH)
            stuck = np.unique(np.r_[self._i[bad], self._j[bad]])
            moved = stuck[(centres[stuck] != self._last[stuck]).any(axis=1)]
            if not len(moved):  # nothing left to undo
                return dist
            centres[moved] = self._last[moved]

    def _push(self, centres: np.ndarray, i: int, j: int, reach: float) -> None:
        """Separate bodies i and j to exactly ``reach``, half the overlap each; a body
        held by a wall passes the share it cannot take to the other (otherwise a pile
        against a wall is pushed into the wall and back without end)."""
        delta = centres[i] - centres[j]
        d = float(np.hypot(delta[0], delta[1]))
        if d >= reach - TOUCH:
            return
        # Coincident centres have no line between them: part them along x.
        normal = delta / d if d > 1e-12 else np.array([1.0, 0.0])
        shift = 0.5 * (reach - d) * normal
        want_i = centres[i] + shift
        new_i = np.clip(want_i, self._lo, self._hi)
        want_j = centres[j] - shift - (want_i - new_i)
        new_j = np.clip(want_j, self._lo, self._hi)
        centres[i] = np.clip(new_i - (want_j - new_j), self._lo, self._hi)
        centres[j] = new_j

    def _clamp(self, centres: np.ndarray) -> np.ndarray:
        """Bodies pushed back inside the walls; which ones had crossed."""
        crossed = ((centres < self._lo) | (centres > self._hi)).any(axis=1)
        if crossed.any():
            np.clip(centres, self._lo, self._hi, out=centres)
        return crossed

    def contacts_between(self, first, second) -> int:
        """Contacts counted between bodies of index set ``first`` and ``second`` (a pair
        inside one set once)."""
        a, b = (
            set(np.asarray(first, dtype=int).tolist()),
            set(np.asarray(second, dtype=int).tolist()),
        )
        total = 0
        for k, n in enumerate(self.pair_events):
            if n and (
                (self._i[k] in a and self._j[k] in b) or (self._i[k] in b and self._j[k] in a)
            ):
                total += int(n)
        return total


def class_counts(bodies: Bodies, dogs, sheep) -> dict:
    """Contacts per pair class, the dogs and the sheep robots given by their body indices
    (the names results.csv and herding_sim use)."""
    dogs, sheep = np.asarray(dogs, dtype=int), np.asarray(sheep, dtype=int)
    return {
        'contacts_dog_dog': bodies.contacts_between(dogs, dogs),
        'contacts_dog_sheep': bodies.contacts_between(dogs, sheep),
        'contacts_sheep_sheep': bodies.contacts_between(sheep, sheep),
        'contacts_dog_wall': int(bodies.wall_events[dogs].sum()),
        'contacts_sheep_wall': int(bodies.wall_events[sheep].sum()),
    }
