"""One validation path: every setting admits what its metadata declares, refuses the rest
by name, from Python, ``--set`` (herding_sim and the study) and ROS alike.

The bad values are derived from each field's metadata, so a field added later is tested
by the same rules without a line here.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from herding_ros.control.practical import PracticalSettings
from herding_ros.control.predictive import PredictiveSettings
from herding_ros.control.registry import ControlSpec
from herding_ros.core.validation import admit
from herding_ros.nodes.herding_sim import main as sim_main
from herding_ros.sim.scenario import Scenario, default_arena
from herding_ros.study.montecarlo import main as study_main

FIELDS = {f.name: f for f in dataclasses.fields(Scenario)}
KIND_FIELDS = [(PracticalSettings, f) for f in dataclasses.fields(PracticalSettings)] + [
    (PredictiveSettings, f) for f in dataclasses.fields(PredictiveSettings)
]


def bad_values(f: dataclasses.Field) -> list:
    """Values the field's metadata refuses."""
    meta = f.metadata
    lo, hi = meta['range']
    open_lo, open_hi = meta['open']
    out = []
    if not meta['optional']:
        out.append(None)
    if meta['choices'] is not None:
        flag = isinstance(meta['choices'][0], bool)
        return out + ([1, 'yes'] if flag else ['nonsense', 3])
    if lo is not None and meta['parse'] is None:
        out += ['1', float('nan'), math.inf, True]
        below = lo if open_lo else lo - 1.0
        if (lo > 0 or open_lo or not meta['optional']) and below != meta['off']:
            out.append(below)  # (0 is the second spelling of off where ``off`` says so)
        out.append(hi if open_hi else hi * 2 + 1)
        if meta['integer']:
            out.append(lo + 0.5)
        if not meta['auto']:
            out.append('auto')
    return out


def _cases():
    for name, f in FIELDS.items():
        for value in bad_values(f):
            if value is None and name in ('sheep', 'dogs'):
                continue  # a run's start: no default to refuse in favour of
            yield pytest.param(name, value, id=f'{name}={value!r}')


def test_every_setting_declares_what_it_admits():
    """A range, a set of choices or a parser for each field: none is admitted unchecked."""
    for f in list(FIELDS.values()) + [f for _, f in KIND_FIELDS]:
        meta = f.metadata
        declared = meta['range'][0] is not None or meta['choices'] or meta['parse']
        assert declared, f'{f.name} admits anything'


@pytest.mark.parametrize('name,value', list(_cases()))
def test_a_bad_value_of_any_setting_is_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        default_arena().with_(**{name: value})


@pytest.mark.parametrize(
    'cls,f,value',
    [
        pytest.param(cls, f, v, id=f'{cls.__name__}.{f.name}={v!r}')
        for cls, f in KIND_FIELDS
        for v in bad_values(f)
    ],
)
def test_a_bad_per_kind_setting_is_refused_by_name(cls, f, value):
    with pytest.raises(ValueError, match=f.name):
        cls(**{f.name: value})


def test_numbers_are_stored_as_declared_and_off_has_one_spelling():
    spec = ControlSpec(
        k_s=1, control_rate=20, team_iterations=3.0, comm_rate=0, dog_separation=0, arena=[]
    )
    assert isinstance(spec.k_s, float) and isinstance(spec.control_rate, float)
    assert spec.team_iterations == 3 and isinstance(spec.team_iterations, int)
    assert spec.comm_rate is None and spec.dog_separation is None and spec.arena is None
    # 0 is not "no cap" where a cap of 0 would stop the robot: refused, not read as off
    for name in ('dog_max_speed', 'sheep_max_speed', 'collision_radius'):
        with pytest.raises(ValueError, match=name):
            ControlSpec(**{name: 0.0})
    assert admit(FIELDS['comm_drop'].metadata, 0.5, 'comm_drop') == 0.5
    with pytest.raises(ValueError, match=r'comm_drop must be a number in \[0, 1\)'):
        ControlSpec(comm_drop=1.0)


@pytest.mark.parametrize(
    'name,value',
    [
        ('dog_max_speed', '-1'),
        ('comm_drop', '1'),
        ('p1', '0'),
        ('team_iterations', '2.5'),
        ('collision', '1'),
        ('walls', 'maybe'),
        ('zones', '[[0, 0, -1]]'),
        ('practical.gain', '-4'),
        ('predictive.rho', '-1'),
    ],
)
def test_bad_sets_exit_2_by_name_in_herding_sim_and_the_study(name, value, tmp_path, capsys):
    for main in (sim_main, study_main):
        argv = ['--set', f'{name}={value}', '--out', str(tmp_path / main.__module__)]
        if main is study_main:
            argv += ['--sheep', '2', '--dogs', '2', '--runs', '1']
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2, (main.__module__, err)
        assert name.split('.')[-1] in err and len(err.strip().splitlines()) == 1, err


def test_numbers_written_without_a_point_are_numbers(tmp_path):
    """1e-4 is a number in --set and in files (PyYAML alone reads it as a string, which
    the setting would refuse); a quoted one stays text and is refused by name."""
    from herding_ros.sim.scenario import load_scenario, parse_set

    assert parse_set('team_tolerance=1e-4') == {'team_tolerance': 1e-4}
    scenario = load_scenario(_write(tmp_path, 'team_tolerance: 1e-4\ncomm_latency: 5E-2\n'))
    assert scenario.team_tolerance == 1e-4 and scenario.comm_latency == 0.05
    with pytest.raises(ValueError, match='team_tolerance'):
        load_scenario(_write(tmp_path, "team_tolerance: '1e-4'\n"))


def _write(tmp_path, text: str):
    """A scenario file: two sheep, a dog, and ``text``."""
    path = tmp_path / 'scenario.yaml'
    path.write_text('sheep: [[1.0, 0.5], [1.2, 0.4]]\ndogs: [[-0.5, 0.5]]\n' + text)
    return path
