"""The arena as it is: robots with wheels, motion capture with noise and delay, walls.

``simulate`` runs this loop for every scenario that is not the paper's ideal one
(``Scenario.ideal``).  Per control tick (``control_rate``, zero-order hold):

1. The controller reads the newest motion-capture frame of each robot that has
   arrived: frames are taken at ``mocap_rate`` from the true state, with Gaussian
   position and heading noise, reach the controller ``mocap_latency`` later, and
   each robot misses a frame with probability ``mocap_drop`` (it then keeps its
   last pose).  Robots are seen at their offset points, sheep robots too, so the
   controller models the point a sheep robot actually steers.
2. The policy's dog velocities are capped at ``dog_max_speed`` and, for robot
   dogs, turned into (v, omega) by the offset-point map and the differential-
   drive limit (``wheel_max_speed``: v and omega saturate together).  Sheep
   robots do the same with ``sheepdynamics`` at their offset points, from the
   same frames, capped at ``sheep_max_speed``, and stop short of a body within
   ``sheep_reach`` ahead of them (``unicycle.bumper``: they still turn).  The
   controller is told where the robots' bodies are (``row_modifiers.BodyRows.place``,
   from the seen headings).  Robot dogs' velocities then pass dog_controller's last
   check, the geofence (``core.limits.geofence``): no command drives a dog off the table.
   Commands reach the wheels ``cmd_latency`` later; one is lost with probability
   ``cmd_drop`` (the robot keeps the previous one).
3. Physics over the tick in ``substeps``: wheel speeds follow their commands
   within ``max_acceleration``; unicycles move on exact arcs; virtual sheep follow
   the (capped) model by RK4 from the true dog offset points.  Robots are bodies
   (discs of ``robot_radius``, sim/contact.py): after every sub-step no two overlap
   and none crosses a wall; they push each other, stall against each other and
   slide along walls, and every contact is counted per pair class.  Point agents
   have no body and only stop at the walls.

The trajectory holds the *true* positions (robot centres, virtual sheep points),
so margins, distances and speeds are measured, not estimated from noisy frames.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from herding_ros.core.limits import GEOFENCE_CLEARANCE, cap_speed, geofence
from herding_ros.core.model import CoincidentAgentsError
from herding_ros.core.rk4 import rk4_step
from herding_ros.core.row_modifiers import BodyRows
from herding_ros.core.unicycle import (
    accelerate_wheels,
    body_offsets,
    bumper,
    diff_drive_limit,
    offset_points,
    wheel_speeds,
)
from herding_ros.sim.contact import Bodies, class_counts
from herding_ros.sim.outcome import Trajectory, finish


def initial_headings(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Dogs face the flock's centre, sheep face their goal (as placed in the arena)."""
    sheep = np.asarray(scenario.sheep, dtype=float)
    dogs = np.asarray(scenario.dogs, dtype=float)
    flock = sheep.mean(axis=0)
    dog_th = np.arctan2(flock[1] - dogs[:, 1], flock[0] - dogs[:, 0])
    goal = np.asarray(scenario.goal, dtype=float)
    sheep_th = np.arctan2(goal[1] - sheep[:, 1], goal[0] - sheep[:, 0])
    return dog_th, sheep_th


def _poses(points: np.ndarray, theta: np.ndarray, d: float) -> np.ndarray:
    """Unicycle poses (k, 3) whose offset points are ``points``."""
    centres = points - d * np.c_[np.cos(theta), np.sin(theta)]
    return np.c_[centres, theta]


class MotionCapture:
    """Frames of every robot: taken at a rate, noisy, delayed, sometimes missed."""

    def __init__(self, scenario, rng: np.random.Generator, first: np.ndarray) -> None:
        self.period = 1.0 / scenario.mocap_rate
        self.latency = scenario.mocap_latency
        self.noise, self.heading_noise = scenario.mocap_noise, scenario.mocap_heading_noise
        self.drop, self.rng = scenario.mocap_drop, rng
        self.frames: deque = deque()
        self.seen = first.copy()  # what the controller has, per robot
        self.age = np.zeros(len(first))
        self.next_frame = 0.0

    def capture(self, t: float, truth: np.ndarray) -> None:
        while self.next_frame <= t + 1e-12:
            frame = truth.copy()
            if self.noise:
                frame[:, :2] += self.rng.normal(0.0, self.noise, (len(frame), 2))
            if self.heading_noise:
                frame[:, 2] += self.rng.normal(0.0, self.heading_noise, len(frame))
            kept = (
                (self.rng.random(len(frame)) >= self.drop)
                if self.drop
                else np.ones(len(frame), dtype=bool)
            )
            self.frames.append((self.next_frame, frame, kept))
            self.next_frame += self.period

    def read(self, t: float) -> np.ndarray:
        """Poses as the controller sees them at time t (newest frame that has arrived)."""
        while self.frames and self.frames[0][0] + self.latency <= t + 1e-12:
            stamp, frame, kept = self.frames.popleft()
            self.seen[kept] = frame[kept]
            self.age[kept] = stamp
        return self.seen


class CommandLink:
    """Wheel-speed commands that reach the robots late, or not at all."""

    def __init__(self, count: int, latency: float, drop: float, rng: np.random.Generator) -> None:
        self.latency, self.drop, self.rng = latency, drop, rng
        self.queue: deque = deque()
        self.target = np.zeros((count, 2))  # commanded (left, right) per robot

    def send(self, t: float, wheels: np.ndarray) -> None:
        kept = (
            (self.rng.random(len(wheels)) >= self.drop)
            if self.drop
            else np.ones(len(wheels), dtype=bool)
        )
        self.queue.append((t + self.latency, wheels.copy(), kept))

    def deliver(self, t: float) -> None:
        while self.queue and self.queue[0][0] <= t + 1e-12:
            _, wheels, kept = self.queue.popleft()
            self.target[kept] = wheels[kept]


def wheel_commands(
    u: np.ndarray, theta: np.ndarray, d: float, wheel_base: float, wheel_max: float
) -> np.ndarray:
    """(k, 2) wheel speeds moving each offset point at u, scaled to the wheels' top speed.

    The offset-point map gives (v, omega); one factor per robot keeps the faster
    wheel at ``wheel_max``, so the offset point keeps its direction of motion.
    """
    c, s = np.cos(theta), np.sin(theta)
    v = c * u[:, 0] + s * u[:, 1]
    w = (-s * u[:, 0] + c * u[:, 1]) / d
    return np.c_[wheel_speeds(*diff_drive_limit(v, w, wheel_base, wheel_max), wheel_base)]


def _follow(wheels: np.ndarray, target: np.ndarray, max_change: float | None) -> np.ndarray:
    """Wheel speeds moved towards their targets within the acceleration limit."""
    if max_change is None:
        return target.copy()
    return accelerate_wheels(wheels, target, max_change)


def _drive(poses: np.ndarray, wheels: np.ndarray, wheel_base: float, h: float) -> None:
    """Unicycles on exact arcs over h with constant wheel speeds (in place)."""
    v = 0.5 * (wheels[:, 0] + wheels[:, 1])
    w = (wheels[:, 1] - wheels[:, 0]) / wheel_base
    th = poses[:, 2]
    th2 = th + w * h
    straight = np.abs(w) < 1e-9
    safe_w = np.where(straight, 1.0, w)
    r = v / safe_w
    dx = np.where(straight, v * h * np.cos(th), r * (np.sin(th2) - np.sin(th)))
    dy = np.where(straight, v * h * np.sin(th), -r * (np.cos(th2) - np.cos(th)))
    poses[:, 0] += dx
    poses[:, 1] += dy
    poses[:, 2] = np.arctan2(np.sin(th2), np.cos(th2))


def _clamp(xy: np.ndarray, bounds, radius: float) -> int:
    """Keep points (bodies of ``radius``) inside the arena; how many touched a wall."""
    if bounds is None:
        return 0
    xmin, xmax, ymin, ymax = bounds
    lo = np.array([xmin + radius, ymin + radius])
    hi = np.array([xmax - radius, ymax - radius])
    outside = (xy < lo) | (xy > hi)
    np.clip(xy, lo, hi, out=xy)
    return int(outside.any(axis=1).sum())


class RobotBodies:
    """The run's robot bodies (dogs, then sheep robots) and the point agents' walls.

    Robots are discs of ``robot_radius`` (sim/contact.py); point agents (the paper's
    dogs, virtual sheep) have no body and only stop at the walls.
    """

    def __init__(self, scenario, dogs: np.ndarray, sheep: np.ndarray) -> None:
        self.bounds = scenario.arena
        self.dog_robot = scenario.dog_mode == 'robot'
        self.sheep_robot = scenario.sheep_mode == 'robot'
        self.m, self.n = len(dogs), len(sheep)
        count = self.m * self.dog_robot + self.n * self.sheep_robot
        self.discs = Bodies(count, scenario.robot_radius, self.bounds)
        names = ([f'dog{k + 1}' for k in range(self.m)] if self.dog_robot else []) + (
            [f'sheep{i + 1}' for i in range(self.n)] if self.sheep_robot else []
        )
        self.discs.check_apart(self._centres(dogs, sheep), names)
        self.resolve(dogs, sheep)

    def _centres(self, dogs: np.ndarray, sheep: np.ndarray) -> np.ndarray:
        parts = ([dogs[:, :2]] if self.dog_robot else []) + (
            [sheep[:, :2]] if self.sheep_robot else []
        )
        return np.concatenate(parts) if parts else np.zeros((0, 2))

    def resolve(self, dogs: np.ndarray, sheep: np.ndarray) -> None:
        """Robots pushed apart and inside the walls, point agents inside the walls (in
        place)."""
        centres = self._centres(dogs, sheep)
        self.discs.resolve(centres)
        k = 0
        if self.dog_robot:
            dogs[:, :2] = centres[: self.m]
            k = self.m
        else:
            _clamp(dogs[:, :2], self.bounds, 0.0)
        if self.sheep_robot:
            sheep[:, :2] = centres[k:]
        else:
            _clamp(sheep[:, :2], self.bounds, 0.0)

    def counts(self) -> dict:
        """Contacts per pair class (robots only; point agents never touch)."""
        dogs = np.arange(self.m) if self.dog_robot else []
        start = self.m if self.dog_robot else 0
        sheep = start + np.arange(self.n) if self.sheep_robot else []
        return class_counts(self.discs, dogs, sheep)


def simulate_arena(scenario, policy):
    """Run ``policy`` on a non-ideal scenario; returns a Trajectory with its metrics."""
    return ArenaRun(scenario, policy).run()


class ArenaRun:
    """One run of the arena loop: the true robots, the motion capture, the command link."""

    def __init__(self, scenario, policy) -> None:
        self.scenario, self.policy = scenario, policy
        self.model = scenario.model
        self.rng = np.random.default_rng(scenario.seed)
        self.d = scenario.offset_distance
        self.dt = 1.0 / scenario.control_rate
        self.h = self.dt / scenario.substeps
        self.n, self.m = len(scenario.sheep), len(scenario.dogs)
        self.dog_robot = scenario.dog_mode == 'robot'
        self.sheep_robot = scenario.sheep_mode == 'robot'
        dog_th, sheep_th = initial_headings(scenario)
        d = self.d
        self.dogs = _poses(np.asarray(scenario.dogs, float), dog_th, d if self.dog_robot else 0.0)
        self.sheep = _poses(
            np.asarray(scenario.sheep, float), sheep_th, d if self.sheep_robot else 0.0
        )
        if not self.dog_robot:
            self.dogs[:, 2] = 0.0
        if not self.sheep_robot:
            self.sheep[:, 2] = 0.0
        self.bodies = RobotBodies(scenario, self.dogs, self.sheep)
        self.mocap = MotionCapture(scenario, self.rng, np.r_[self.dogs, self.sheep])
        self.link = CommandLink(self.m + self.n, scenario.cmd_latency, scenario.cmd_drop, self.rng)
        self.wheels = np.zeros((self.m + self.n, 2))
        acc = scenario.max_acceleration
        self.max_change = None if acc is None else acc * self.h
        self.controller = getattr(policy, 'controller', None)  # its collision rows see bodies

    def run(self):
        sc, m, n, dt = self.scenario, self.m, self.n, self.dt
        ticks = sc.ticks
        sheep_rec = np.empty((ticks + 1, n, 2))
        dog_rec = np.empty((ticks + 1, m, 2))
        vel = np.zeros((ticks, m, 2))
        sheep_rec[0], dog_rec[0] = self.sheep[:, :2], self.dogs[:, :2]
        traj = Trajectory(np.arange(ticks + 1) * dt, sheep_rec, dog_rec, vel)
        done, top_sheep = ticks, 0.0
        self.mocap.capture(0.0, np.r_[self.dogs, self.sheep])
        for k in range(ticks):
            try:
                out = self._tick(k * dt)
            except CoincidentAgentsError as exc:
                traj.error = f'tick {k}: {exc}'
                done = k
                break
            traj.record(out)
            vel[k] = (self.dogs[:, :2] - dog_rec[k]) / dt
            step = np.linalg.norm(self.sheep[:, :2] - sheep_rec[k], axis=1).max()
            top_sheep = max(top_sheep, float(step) / dt)
            sheep_rec[k + 1], dog_rec[k + 1] = self.sheep[:, :2], self.dogs[:, :2]
        traj.contacts = self.bodies.counts()
        finish(sc, traj, done)
        traj.metrics.update(max_sheep_speed=top_sheep, off_table=_off_table(traj, sc.arena))
        return traj

    def _tick(self, t: float):
        """The policy on the newest frames, the commands sent, the tick's physics."""
        m, d = self.m, self.d
        seen = self.mocap.read(t)
        seen_dogs, seen_sheep = seen[:m], seen[m:]
        dog_pts = offset_points(seen_dogs, d) if self.dog_robot else seen_dogs[:, :2]
        sheep_pts = offset_points(seen_sheep, d) if self.sheep_robot else seen_sheep[:, :2]
        bodies = None if self.controller is None else self.controller.find(BodyRows)
        if bodies is not None:
            bodies.place(
                body_offsets(seen_sheep, d if self.sheep_robot else 0.0),
                body_offsets(seen_dogs, d if self.dog_robot else 0.0),
            )
        out = self.policy(sheep_pts, dog_pts)
        cmd = np.zeros((m + self.n, 2))
        cmd[:m] = self._dog_commands(out, dog_pts, seen_dogs)
        if self.sheep_robot:
            cmd[m:] = self._sheep_commands(sheep_pts, dog_pts, seen_sheep, seen_dogs)
        self.link.send(t, cmd)
        self._physics(t)
        if not np.isfinite(self.sheep).all():
            raise CoincidentAgentsError('sheep state became non-finite')
        return out

    def _dog_commands(self, out, dog_pts, seen_dogs) -> np.ndarray:
        """Capped, geofenced (dog_controller's last check, as on the table), as wheels."""
        sc = self.scenario
        u = cap_speed(np.asarray(out.u, dtype=float).reshape(self.m, 2), sc.dog_max_speed)
        if not np.isfinite(u).all():
            u = np.zeros((self.m, 2))
        if not self.dog_robot:
            return u  # a point dog's "wheels" are its velocity
        clearance = sc.robot_radius + GEOFENCE_CLEARANCE
        u = geofence(u, dog_pts, seen_dogs, sc.arena, sc.wall_margin, clearance)[0]
        return wheel_commands(u, seen_dogs[:, 2], self.d, sc.wheel_base, sc.wheel_max_speed)

    def _sheep_commands(self, sheep_pts, dog_pts, seen_sheep, seen_dogs) -> np.ndarray:
        """sheepdynamics at the sheep robots' offset points, capped, bumpered, as wheels."""
        sc = self.scenario
        u_s = cap_speed(self.model.velocity(sheep_pts, dog_pts), sc.sheep_max_speed)
        others = np.r_[seen_sheep[:, :2], seen_dogs[:, :2]]
        u_s = bumper(u_s, seen_sheep, others, sc.sheep_reach)
        return wheel_commands(u_s, seen_sheep[:, 2], self.d, sc.wheel_base, sc.wheel_max_speed)

    def _physics(self, t: float) -> None:
        """The tick's sub-steps: wheels, arcs or RK4, contacts, motion-capture frames."""
        sc, m, h, link = self.scenario, self.m, self.h, self.link
        for s in range(sc.substeps):
            ts = t + s * h
            link.deliver(ts)
            if self.dog_robot:
                self.wheels[:m] = _follow(self.wheels[:m], link.target[:m], self.max_change)
                _drive(self.dogs, self.wheels[:m], sc.wheel_base, h)
            else:
                self.dogs[:, :2] += h * link.target[:m].copy()
            dog_now = offset_points(self.dogs, self.d) if self.dog_robot else self.dogs[:, :2]
            if self.sheep_robot:
                self.wheels[m:] = _follow(self.wheels[m:], link.target[m:], self.max_change)
                _drive(self.sheep, self.wheels[m:], sc.wheel_base, h)
            else:
                self.sheep[:, :2] = sheep_rk4_capped(
                    self.model, self.sheep[:, :2], dog_now, h, sc.sheep_max_speed
                )
            self.bodies.resolve(self.dogs, self.sheep)
            self.mocap.capture(ts + h, np.r_[self.dogs, self.sheep])


def sheep_rk4_capped(
    model, xs: np.ndarray, xd: np.ndarray, h: float, cap: float | None
) -> np.ndarray:
    """One RK4 step of the (capped) sheep model with the dogs held at xd."""

    def f(x, d):
        return cap_speed(model._velocity(x, d), cap)

    return rk4_step(f, xs, xd, 0.0, h)


def _off_table(traj, bounds) -> bool:
    """Whether any recorded position lies outside the arena (never, with the walls)."""
    if bounds is None:
        return False
    xmin, xmax, ymin, ymax = bounds
    pts = np.concatenate([traj.sheep.reshape(-1, 2), traj.dogs.reshape(-1, 2)])
    return bool(
        (
            (pts[:, 0] < xmin - 1e-9)
            | (pts[:, 0] > xmax + 1e-9)
            | (pts[:, 1] < ymin - 1e-9)
            | (pts[:, 1] > ymax + 1e-9)
        ).any()
    )
