"""Unicycle robots driven as single integrators through an offset point (label ``omega``).

A point at distance d ahead of the wheel axle, p = (x + d cos th, y + d sin th),
moves with p_dot = R(th) diag(1, d) (v, omega) = M (v, omega).  M is invertible for
d > 0, so any planar velocity u of p maps to

    v = cos(th) u_x + sin(th) u_y,    omega = (-sin(th) u_x + cos(th) u_y) / d.

The paper's M is checked against finite differences of the kinematics in the tests.
Limits on v and omega scale (v, omega) together, so p still moves along u, only slower.
"""

from __future__ import annotations

import math

import numpy as np

from herding_ros.core.validation import check_finite, check_positive


def offset_point(x: float, y: float, theta: float, d: float) -> tuple[float, float]:
    """The point d ahead of the robot's centre along its heading."""
    return (x + d * math.cos(theta), y + d * math.sin(theta))


def offset_points(poses: np.ndarray, d: float) -> np.ndarray:
    """Offset points (k, 2) of unicycle poses (k, 3) = (x, y, theta)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    return poses[:, :2] + d * np.c_[np.cos(poses[:, 2]), np.sin(poses[:, 2])]


def body_offsets(poses: np.ndarray, d: float) -> np.ndarray:
    """Body centre minus offset point (k, 2) of unicycle poses (k, 3): -d (cos, sin);
    zeros for point agents (``d = 0``: the point is the body)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    return -d * np.c_[np.cos(poses[:, 2]), np.sin(poses[:, 2])]


def offset_point_command(
    u_xy, theta: float, d: float, max_v: float | None = None, max_omega: float | None = None
) -> tuple[float, float]:
    """(v, omega) that moves the offset point with velocity ``u_xy`` (inverse of M).

    With ``max_v`` / ``max_omega`` the pair is scaled by one common factor, which
    keeps the offset point's direction of motion.  Raises ValueError on bad input.
    """
    u = np.asarray(u_xy, dtype=float).ravel()
    if u.size != 2 or not np.isfinite(u).all():
        raise ValueError(f'u_xy must be two finite numbers, got {u_xy!r}')
    theta = check_finite('theta', theta)
    d = check_positive('offset distance d', d)
    c, s = math.cos(theta), math.sin(theta)
    v = c * u[0] + s * u[1]
    w = (-s * u[0] + c * u[1]) / d
    return limit_command(v, w, max_v, max_omega)


def limit_command(
    v: float, w: float, max_v: float | None, max_omega: float | None
) -> tuple[float, float]:
    """Scale (v, omega) by one factor so that |v| <= max_v and |omega| <= max_omega."""
    scale = 1.0
    if max_v is not None and abs(v) > max_v:
        scale = min(scale, check_positive('max_v', max_v) / abs(v))
    if max_omega is not None and abs(w) > max_omega:
        scale = min(scale, check_positive('max_omega', max_omega) / abs(w))
    return v * scale, w * scale


def offset_point_velocity(v: float, w: float, theta: float, d: float) -> tuple[float, float]:
    """The forward map M (v, omega): velocity of the offset point."""
    c, s = math.cos(theta), math.sin(theta)
    return (c * v - s * d * w, s * v + c * d * w)


def unicycle_step(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Exact integration of unicycle kinematics over dt with constant (v, omega)."""
    x, y, th = pose
    if abs(w) < 1e-9:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    th2 = th + w * dt
    r = v / w
    return np.array(
        [
            x + r * (math.sin(th2) - math.sin(th)),
            y - r * (math.cos(th2) - math.cos(th)),
            math.atan2(math.sin(th2), math.cos(th2)),
        ]
    )


def wheel_speeds(v, w, wheel_base: float):
    """(left, right) wheel speeds of a differential-drive robot moving at (v, omega).

    Numbers or arrays (one robot per entry), like the two functions below.
    """
    half = 0.5 * wheel_base * w
    return v - half, v + half


def diff_drive_limit(v, w, wheel_base: float, wheel_max_speed: float):
    """(v, omega) scaled by one factor so that neither wheel exceeds ``wheel_max_speed``.

    |v| + |omega| b / 2 is the faster wheel's speed, so v and omega saturate
    together; one common factor keeps the offset point's direction of motion.
    """
    fastest = np.abs(v) + 0.5 * wheel_base * np.abs(w)
    scale = np.minimum(1.0, wheel_max_speed / np.maximum(fastest, 1e-12))
    return v * scale, w * scale


def accelerate_wheels(current, target, max_change: float):
    """Each wheel speed moved towards its target by at most ``max_change`` (a_max * dt).

    ``current`` and ``target`` are (left, right) pairs, or (k, 2) arrays for k robots.
    Both wheels are slowed by the same fraction of their change, so a robot that
    cannot follow its command at once still turns the way it was told.
    """
    current, target = np.asarray(current, dtype=float), np.asarray(target, dtype=float)
    delta = target - current
    biggest = np.abs(delta).max(axis=-1, keepdims=True)
    out = current + np.minimum(1.0, max_change / np.maximum(biggest, 1e-12)) * delta
    return tuple(out) if out.ndim == 1 else out


def bumper(u: np.ndarray, poses: np.ndarray, obstacles: np.ndarray, reach: float) -> np.ndarray:
    """Offset-point velocities ``u`` (k, 2) of robots at ``poses`` (k, 3) that drive no
    robot's body towards an obstacle centre within ``reach`` of its own centre.

    A unicycle's centre moves only along its heading, at v = e . u; turning in place
    moves its body (a disc about the centre) nowhere.  So a robot whose centre would
    close on a near obstacle keeps only the part of u across its heading: v = 0, its
    turn unchanged, like a robot stopped by its proximity sensors.  ``obstacles`` may
    include the robots' own centres (a robot is not its own obstacle).
    """
    out = np.array(u, dtype=float, copy=True)
    e = np.c_[np.cos(poses[:, 2]), np.sin(poses[:, 2])]
    centres = poses[:, :2]
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    if not len(obstacles):
        return out
    rel = obstacles[None, :, :] - centres[:, None, :]  # (k, o, 2)
    dist = np.linalg.norm(rel, axis=-1)
    v = np.einsum('ka,ka->k', e, out)
    closing = (dist < reach) & (dist > 1e-9) & (v[:, None] * np.einsum('ka,koa->ko', e, rel) > 0)
    stop = closing.any(axis=1)
    out[stop] -= v[stop, None] * e[stop]
    return out
