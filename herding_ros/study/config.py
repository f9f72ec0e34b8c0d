"""The study's numbers: installed defaults, user files and ``--set`` overrides, deep-merged.

``config/montecarlo.yaml`` holds what only the study has (the families' geometry);
every other key is a Scenario field, whose default lives in the Scenario/ControlSpec
dataclasses and nowhere else.  Files given with ``--config`` and ``key=value``
pairs given with ``--set`` are merged in order, nested mappings key by key
(``practical: {nominal: guard}`` then ``--set practical.slack_penalty=10`` keeps
both).  ``check_config`` validates every key before any run starts.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from herding_ros.sim.scenario import Scenario, config_dir, deep_merge, parse_set, read_yaml

#: The study-only keys (each family's geometry) with the rule each value must meet.
PAPER_GEOMETRY = {
    'zone_radius': 'positive',
    'dog_area': 'box',
    'flock_distance': 'interval',
    'flock_radius': 'positive',
    'min_sheep_separation': 'nonnegative',
    'min_dog_sheep_distance': 'nonnegative',
    'min_dog_zone_clearance': 'nonnegative',
    'transit_goal_distance': 'positive',
    'two_zones_separation': 'positive',
}
ARENA_GEOMETRY = {
    'placement_margin': 'nonnegative',
    'zone_radius': 'interval',
    'zone_count': 'count',
    'goal_in_zone': 'probability',
    'goal_beyond': 'nonnegative',
    'flock_radius': 'positive',
    'min_flock_zone_distance': 'nonnegative',
    'min_sheep_separation': 'nonnegative',
    'min_dog_separation': 'nonnegative',
    'min_dog_sheep_distance': 'nonnegative',
    'min_dog_zone_clearance': 'nonnegative',
    'speed_ratio': 'positive',
}
RECOVERY_GEOMETRY = {
    'placement_margin': 'nonnegative',
    'zone_radius': 'interval',
    'inside_margin': 'nonnegative',
    'goal_in_zone': 'probability',
    'goal_beyond': 'nonnegative',
    'min_sheep_separation': 'nonnegative',
    'dog_distance': 'interval',
    'min_dog_separation': 'nonnegative',
    'min_dog_zone_clearance': 'nonnegative',
    'speed_ratio': 'positive',
}
#: Study keys every family has, with their defaults (here and nowhere else).
COMMON_KEYS = {'model_error': 0.0}
#: Largest model error F: R_S is drawn within +-F/2 of its value, so F < 2 keeps it > 0.
MAX_MODEL_ERROR = 1.5
#: Installed defaults and geometry rules per family.
FAMILY_CONFIG = {
    'adversarial': ('montecarlo.yaml', PAPER_GEOMETRY),
    'transit': ('montecarlo.yaml', PAPER_GEOMETRY),
    'two-zones': ('montecarlo.yaml', PAPER_GEOMETRY),
    'arena': ('montecarlo_arena.yaml', ARENA_GEOMETRY),
    'recovery': ('montecarlo_recovery.yaml', RECOVERY_GEOMETRY),
}
#: Scenario fields a study sets per run, not from its config.
PER_RUN = {'name', 'sheep', 'dogs', 'zones', 'pens', 'goal', 'controller', 'collision'}
SCENARIO_KEYS = {f.name for f in fields(Scenario)} - PER_RUN


def load_config(paths=None, sets=(), family: str = 'adversarial') -> dict:
    """The family's installed defaults, then each file of ``paths``, then each ``--set``."""
    if family not in FAMILY_CONFIG:
        raise ValueError(f'unknown scenario family {family!r}; known: {sorted(FAMILY_CONFIG)}')
    base, geometry = FAMILY_CONFIG[family]
    geometry = {**geometry, 'model_error': 'model_error'}
    with open(config_dir() / base) as fh:
        config = {**COMMON_KEYS, **(read_yaml(fh) or {})}
    paths = [] if paths is None else [paths] if isinstance(paths, (str, Path)) else list(paths)
    for one in paths:
        with open(one) as fh:
            user = read_yaml(fh) or {}
        if not isinstance(user, dict):
            raise ValueError(f'{one}: expected a mapping of study keys')
        _known(user, str(one), geometry)
        config = deep_merge(config, user)
    for text in sets:
        user = parse_set(text)
        _known(user, '--set', geometry)
        config = deep_merge(config, user)
    check_config(config, geometry)
    return config


def _known(user: dict, source: str, geometry: dict) -> None:
    unknown = sorted(set(user) - set(geometry) - SCENARIO_KEYS)
    if unknown:
        raise ValueError(
            f'{source}: unknown study keys {unknown}; known: '
            f'{sorted(set(geometry) | SCENARIO_KEYS)}'
        )


def _number(key: str, value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != value
        or value in (float('inf'), float('-inf'))
    ):
        raise ValueError(f'study key {key} must be a finite number, got {value!r}')
    return float(value)


def check_config(config: dict, geometry: dict = PAPER_GEOMETRY) -> None:
    """Raise a ValueError naming the first bad key and value (study geometry keys).

    Scenario keys are checked by building a Scenario from them (``scenario_keys``),
    which the study does for every controller before its first run.
    """
    for key, rule in geometry.items():
        if key not in config:
            raise ValueError(f'study key {key} is missing')
        value = config[key]
        if rule == 'probability':
            if not 0 <= _number(key, value) <= 1:
                raise ValueError(f'study key {key} must be in [0, 1], got {value!r}')
        elif rule == 'count':
            if (
                not isinstance(value, list)
                or len(value) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                or not 1 <= value[0] <= value[1]
            ):
                raise ValueError(
                    f'study key {key} must be integers [low, high], 1 <= low <= high, got {value!r}'
                )
        elif rule == 'model_error':
            if not 0 <= _number(key, value) <= MAX_MODEL_ERROR:
                raise ValueError(
                    f'study key {key} must be in [0, {MAX_MODEL_ERROR}], got {value!r}'
                )
        elif rule in ('positive', 'nonnegative'):
            v = _number(key, value)
            if v < 0 or (rule == 'positive' and v == 0):
                raise ValueError(f'study key {key} must be {rule}, got {value!r}')
        elif rule == 'interval':
            if not isinstance(value, list) or len(value) != 2:
                raise ValueError(f'study key {key} must be [low, high], got {value!r}')
            lo, hi = (_number(key, v) for v in value)
            if not 0 <= lo <= hi:
                raise ValueError(f'study key {key} must be 0 <= low <= high, got {value!r}')
        elif rule == 'box':
            if not isinstance(value, list) or len(value) != 4:
                raise ValueError(f'study key {key} must be [xmin, xmax, ymin, ymax], got {value!r}')
            xmin, xmax, ymin, ymax = (_number(key, v) for v in value)
            if not (xmin < xmax and ymin < ymax):
                raise ValueError(
                    f'study key {key} needs xmin < xmax and ymin < ymax, got {value!r}'
                )


def scenario_keys(config: dict) -> dict:
    """The Scenario fields the config sets (everything but the families' geometry)."""
    return {k: v for k, v in config.items() if k in SCENARIO_KEYS}
