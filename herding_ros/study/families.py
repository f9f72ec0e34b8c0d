"""Seeded random scenarios for the Monte Carlo study: the three scenario families.

* ``adversarial``: the paper's layout, goal at the centre of the one zone.
* ``transit``: one zone on the flock's straight way to a goal beyond it.
* ``two-zones``: the paper's Fig. 6: goal inside zone B, zone A on the way.
* ``arena``: the real table: flock, dogs and zones anywhere on it, the goal in a
  zone or beyond one, every agent a speed-capped Khepera robot, motion capture
  with noise and latency, walls (config/montecarlo_arena.yaml).
* ``recovery``: the table and its robots, one zone with every sheep inside it and
  the dogs 1-2 m away: they must bring the flock out within ``recovery_limit``
  and hold it (config/montecarlo_recovery.yaml).

Every number comes from the study config (config/montecarlo.yaml); the random
stream comes only from ``seed``, so any single run can be rebuilt alone.
"""

from __future__ import annotations

import numpy as np

from herding_ros.sim.scenario import Scenario
from herding_ros.study.config import scenario_keys

FAMILIES = ('adversarial', 'transit', 'two-zones', 'arena', 'recovery')
#: What the controller knows of the sheep (results.csv column ``model``).
MODELS = ('known', 'nominal', 'adaptive')
_MAX_TRIES = 10_000
#: The cells (sheep counts, dog counts) a family's study runs unless told: the paper's
#: Tables I-II for the open-plane families, the group's hardware scale on the table.
DEFAULT_CELLS = {'arena': ((1, 2, 3, 4, 5), (1, 2, 3)), 'recovery': ((1, 2), (1, 2))}
PAPER_CELLS = ((2, 4, 6, 8, 10), (2, 4, 6, 8, 10))


def run_seed(base_seed: int, n_sheep: int, n_dogs: int, run: int) -> int:
    """The seed of run ``run`` of cell (n, m): derived from the study seed, stable forever."""
    return int(np.random.SeedSequence([base_seed, n_sheep, n_dogs, run]).generate_state(1)[0])


def true_model(nominal: Scenario, error: float, seed: int) -> Scenario:
    """``nominal`` with its sheep parameters drawn around the nominal ones (model error F).

    k_S, k_G, k_D log-uniform within a factor 1 + F, R_S uniform within +-F/2 of its
    value, the goal moved by up to F x R_p (the first zone's radius) in a uniform
    direction.  The stream is the run's seed extended by a constant, so the draw does
    not disturb the layout and is the same for every model variant of a run.  The
    dog-sheep collision radius stays the nominal one (``collision_radius``, else the
    nominal R_S): it is the robots' physical clearance, the same for every variant,
    not a behaviour of the flock the controller would have to learn.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6D6F64656C]))
    spread = np.log1p(error)
    k_s, k_g, k_d = (
        v * float(np.exp(rng.uniform(-spread, spread)))
        for v in (nominal.k_s, nominal.k_g, nominal.k_d)
    )
    r_s = nominal.r_s * (1.0 + rng.uniform(-0.5 * error, 0.5 * error))
    radius = nominal.zones[0][2] if nominal.zones else 0.3
    rho, ang = error * radius * rng.uniform(), rng.uniform(0.0, 2.0 * np.pi)
    goal = (nominal.goal[0] + rho * np.cos(ang), nominal.goal[1] + rho * np.sin(ang))
    clearance = nominal.collision_radius or nominal.r_s
    return nominal.with_(
        k_s=k_s, k_g=k_g, k_d=k_d, r_s=max(r_s, 1e-3), goal=goal, collision_radius=clearance
    )


def _in_disc(rng, centre: np.ndarray, radius: float) -> np.ndarray:
    """A point uniform in the disc (radius first, then angle: the streams depend on it)."""
    rho, ang = radius * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
    return centre + rho * np.array([np.cos(ang), np.sin(ang)])


def _place(rng, count, sample, ok) -> np.ndarray:
    """Rejection sampling: ``count`` points from ``sample()`` each passing ``ok(p, placed)``."""
    placed: list[np.ndarray] = []
    for _ in range(_MAX_TRIES):
        if len(placed) == count:
            break
        p = sample()
        if ok(p, placed):
            placed.append(p)
    if len(placed) < count:
        raise ValueError(
            f'could not place {count} agents with the configured spacing; '
            'enlarge the area or reduce the minimum distances'
        )
    return np.array(placed)


def random_scenario(
    family: str,
    n_sheep: int,
    n_dogs: int,
    seed: int,
    config: dict,
    controller: str = 'paper',
    collision: bool = True,
) -> Scenario:
    """Draw one initial state of ``family`` from ``seed`` with the study ``config``."""
    if family not in FAMILIES:
        raise ValueError(f'scenario family must be one of {FAMILIES}, got {family!r}')
    rng = np.random.default_rng(seed)
    table = {'arena': ('placement_margin', _arena), 'recovery': ('inside_margin', _recovery)}
    if family in table:
        key, draw = table[family]
        if key not in config:
            raise ValueError(
                f"the {family} family needs its own config: load_config(family='{family}')"
            )
        return draw(rng, n_sheep, n_dogs, seed, config, controller, collision)
    return _open_plane(rng, family, n_sheep, n_dogs, seed, config, controller, collision)


def _open_plane(
    rng,
    family: str,
    n_sheep: int,
    n_dogs: int,
    seed: int,
    config: dict,
    controller: str,
    collision: bool,
) -> Scenario:
    """The paper's families: zones, goal and flock along one random direction, dogs in
    ``dog_area`` (the draws in this order: the streams depend on it)."""
    rp = float(config['zone_radius'])
    phi = rng.uniform(0.0, 2.0 * np.pi)
    way = np.array([np.cos(phi), np.sin(phi)])  # from the protected zone towards the flock
    zones, goal, origin = _open_plane_zones(family, way, rp, config)
    lo, hi = config['flock_distance']
    centre = origin + way * rng.uniform(lo, hi)
    r_flock = float(config['flock_radius'])
    sep = float(config['min_sheep_separation'])
    sheep = _place(
        rng,
        n_sheep,
        lambda: _in_disc(rng, centre, r_flock),
        lambda p, pl: all(np.linalg.norm(p - q) >= sep for q in pl),
    )
    xmin, xmax, ymin, ymax = config['dog_area']
    clear_s = float(config['min_dog_sheep_distance'])
    clear_z = float(config['min_dog_zone_clearance'])

    def dog_ok(p, placed):
        if np.linalg.norm(sheep - p, axis=1).min() < clear_s:
            return False
        if any(np.hypot(p[0] - x, p[1] - y) < r + clear_z for x, y, r in zones):
            return False
        return all(np.linalg.norm(p - q) >= sep for q in placed)

    dogs = _place(rng, n_dogs, lambda: rng.uniform([xmin, ymin], [xmax, ymax]), dog_ok)
    return Scenario(
        **scenario_keys(config),
        name=f'{family}_{n_sheep}v{n_dogs}_{seed}',
        goal=goal,
        zones=zones,
        sheep=sheep,
        dogs=dogs,
        collision=collision,
        controller=controller,
    )


def _open_plane_zones(family: str, way: np.ndarray, rp: float, config: dict):
    """(zones, goal, where the flock's distance is measured from) of a paper family."""
    if family == 'adversarial':
        return [(0.0, 0.0, rp)], (0.0, 0.0), np.zeros(2)
    if family == 'transit':
        return [(0.0, 0.0, rp)], tuple(-way * float(config['transit_goal_distance'])), np.zeros(2)
    half = 0.5 * float(config['two_zones_separation'])
    zone_a, zone_b = way * half, -way * half
    return [(*zone_a, rp), (*zone_b, rp)], tuple(zone_b), zone_a


def _robot_keys(config: dict, seed: int) -> dict:
    """The Scenario keys of a table family: dogs at ``speed_ratio`` x the sheep's cap."""
    keys = scenario_keys(config)
    sheep_cap = keys.get('sheep_max_speed')
    if sheep_cap is not None and config.get('speed_ratio') is not None:
        keys['dog_max_speed'] = float(config['speed_ratio']) * float(sheep_cap)
    return {**keys, 'seed': int(seed) % (2**63)}


def _recovery(
    rng, n_sheep: int, n_dogs: int, seed: int, config: dict, controller: str, collision: bool
) -> Scenario:
    """One zone on the table with every sheep inside it, dogs ``dog_distance`` away.

    The goal is the zone's centre (probability ``goal_in_zone``: the flock wants back
    in) or a point ``goal_beyond`` past the zone's edge on the far side from the dogs.
    """
    xmin, xmax, ymin, ymax = config['arena']
    inset = float(config['placement_margin'])
    box_lo, box_hi = np.array([xmin + inset, ymin + inset]), np.array([xmax - inset, ymax - inset])
    r = rng.uniform(*config['zone_radius'])
    centre = rng.uniform(box_lo + r, box_hi - r)
    inner = r - float(config['inside_margin'])
    if inner <= 0:
        raise ValueError('inside_margin leaves no room inside the zone; shrink it')
    sep = float(config['min_sheep_separation'])

    def in_zone():
        return _in_disc(rng, centre, inner)

    sheep = _place(
        rng, n_sheep, in_zone, lambda p, pl: all(np.linalg.norm(p - q) >= sep for q in pl)
    )
    flock = sheep.mean(axis=0)
    lo_d, hi_d = config['dog_distance']
    clear_z, sep_d = float(config['min_dog_zone_clearance']), float(config['min_dog_separation'])

    def around():
        rho, ang = rng.uniform(lo_d, hi_d), rng.uniform(0, 2 * np.pi)
        return flock + rho * np.array([np.cos(ang), np.sin(ang)])

    def dog_ok(p, placed):
        return (
            np.all(p >= box_lo)
            and np.all(p <= box_hi)
            and np.hypot(*(p - centre)) > r + clear_z
            and all(np.linalg.norm(p - q) >= sep_d for q in placed)
        )

    dogs = _place(rng, n_dogs, around, dog_ok)
    goal = centre
    if rng.uniform() >= float(config['goal_in_zone']):
        way = centre - dogs.mean(axis=0)
        way /= max(np.linalg.norm(way), 1e-9)
        goal = np.clip(centre + way * (r + float(config['goal_beyond'])), box_lo, box_hi)
    return Scenario(
        **_robot_keys(config, seed),
        name=f'recovery_{n_sheep}v{n_dogs}_{seed}',
        goal=tuple(map(float, goal)),
        zones=[(*map(float, centre), float(r))],
        sheep=sheep,
        dogs=dogs,
        collision=collision,
        controller=controller,
    )


def _table_zones(rng, config: dict, box_lo: np.ndarray, box_hi: np.ndarray) -> list:
    """``zone_count`` discs of ``zone_radius`` inside the box, 0.1 m apart or more."""
    lo_r, hi_r = config['zone_radius']
    count = int(rng.integers(config['zone_count'][0], config['zone_count'][1] + 1))

    def free_zone(z, placed):
        return all(np.hypot(*(z[:2] - q[:2])) > z[2] + q[2] + 0.1 for q in placed)

    zones = []
    for _ in range(_MAX_TRIES):
        if len(zones) == count:
            break
        r = rng.uniform(lo_r, hi_r)
        c = rng.uniform(box_lo + r, box_hi - r)
        z = np.array([c[0], c[1], r])
        if free_zone(z, zones):
            zones.append(z)
    if len(zones) < count:
        raise ValueError('could not place the zones on the table; shrink zone_radius')
    return zones


def _arena_goal(rng, config: dict, zones: list, sheep: np.ndarray, box: tuple) -> np.ndarray:
    """The centre of a random zone (probability ``goal_in_zone``), else a point
    ``goal_beyond`` past it on the far side from the flock, kept inside ``box``."""
    target = zones[int(rng.integers(len(zones)))]
    if rng.uniform() < float(config['goal_in_zone']):
        return target[:2]
    way = target[:2] - sheep.mean(axis=0)
    way /= max(np.linalg.norm(way), 1e-9)
    return np.clip(target[:2] + way * (target[2] + float(config['goal_beyond'])), *box)


def _arena(
    rng, n_sheep: int, n_dogs: int, seed: int, config: dict, controller: str, collision: bool
) -> Scenario:
    """A random layout on the table: zones inside it, flock and dogs anywhere on it.

    The goal is the centre of one zone (with probability ``goal_in_zone``) or a point
    ``goal_beyond`` past a zone on the far side from the flock, kept on the table.
    Dogs drive at ``speed_ratio`` x the sheep's top speed.
    """
    xmin, xmax, ymin, ymax = config['arena']
    inset = float(config['placement_margin'])
    box_lo, box_hi = np.array([xmin + inset, ymin + inset]), np.array([xmax - inset, ymax - inset])
    zones = _table_zones(rng, config, box_lo, box_hi)
    clear = float(config['min_flock_zone_distance'])
    sep = float(config['min_sheep_separation'])
    r_flock = float(config['flock_radius'])

    def outside_zones(p, margin):
        return all(np.hypot(p[0] - x, p[1] - y) > r + margin for x, y, r in zones)

    centre = _place(
        rng, 1, lambda: rng.uniform(box_lo, box_hi), lambda p, _: outside_zones(p, clear + r_flock)
    )[0]

    def in_flock():
        return _in_disc(rng, centre, r_flock)

    sheep = _place(
        rng,
        n_sheep,
        in_flock,
        lambda p, pl: (
            np.all(p >= box_lo)
            and np.all(p <= box_hi)
            and outside_zones(p, clear)
            and all(np.linalg.norm(p - q) >= sep for q in pl)
        ),
    )
    clear_s = float(config['min_dog_sheep_distance'])

    def dog_ok(p, placed):
        return (
            np.linalg.norm(sheep - p, axis=1).min() >= clear_s
            and outside_zones(p, float(config['min_dog_zone_clearance']))
            and all(np.linalg.norm(p - q) >= sep_d for q in placed)
        )

    sep_d = float(config['min_dog_separation'])
    dogs = _place(rng, n_dogs, lambda: rng.uniform(box_lo, box_hi), dog_ok)
    return Scenario(
        **_robot_keys(config, seed),
        name=f'arena_{n_sheep}v{n_dogs}_{seed}',
        goal=tuple(_arena_goal(rng, config, zones, sheep, (box_lo, box_hi))),
        zones=[tuple(map(float, z)) for z in zones],
        sheep=sheep,
        dogs=dogs,
        collision=collision,
        controller=controller,
    )
