"""The docs say what the code does: the vocabulary table is generated, links resolve."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_vocabulary_table_is_current():
    out = subprocess.run(
        [sys.executable, str(ROOT / 'tools' / 'vocabulary.py')],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out == (ROOT / 'docs' / 'vocabulary.md').read_text(), (
        'regenerate: .venv/bin/python tools/vocabulary.py > docs/vocabulary.md'
    )


def test_settings_are_composed_of_groups_each_field_in_exactly_one():
    """The vocabulary lists the settings by group, so no field may be left out or doubled;
    a group stands alone, validated by the same path, and a spec hands out its groups."""
    import dataclasses

    from herding_ros.control.registry import ControlSpec
    from herding_ros.control.settings import DogLimits, TeamNetworkSettings
    from herding_ros.sim.scenario import Scenario, SensingSettings

    for cls in (ControlSpec, Scenario):
        grouped = [name for names in cls.groups().values() for name in names]
        assert sorted(grouped) == sorted(f.name for f in dataclasses.fields(cls)), cls
    spec = Scenario(sheep=[[1.0, 0.0]], dogs=[[0.0, 1.0]], mocap_noise=0.002, comm_drop=0.1)
    sensing = spec.group('sensing')
    assert isinstance(sensing, SensingSettings) and sensing.mocap_noise == 0.002
    assert spec.group('team network') == TeamNetworkSettings(comm_drop=0.1)
    assert isinstance(spec, DogLimits)
    with pytest.raises(ValueError, match='dog_max_speed'):
        DogLimits(dog_max_speed=-1.0)
    with pytest.raises(ValueError, match='no settings group'):
        spec.group('weather')
    with pytest.raises(dataclasses.FrozenInstanceError):  # a change is a new, checked spec
        spec.dog_max_speed = 1.0
    assert spec.with_(dog_max_speed=0.2).dog_max_speed == 0.2


def test_every_relative_link_in_readme_and_docs_resolves():
    for page in [ROOT / 'README.md', *sorted((ROOT / 'docs').rglob('*.md'))]:
        for target in re.findall(r'\]\(([^)#:]+)(?:#[^)]*)?\)', page.read_text()):
            assert (page.parent / target).exists(), f'{page.name}: broken link {target}'


def _slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it."""
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return text.replace(' ', '-')


def test_every_anchor_in_readme_and_docs_names_a_heading():
    for page in [ROOT / 'README.md', *sorted((ROOT / 'docs').rglob('*.md'))]:
        for target, anchor in re.findall(r'\]\(([^)#:\s]*)#([^)\s]+)\)', page.read_text()):
            linked = (page.parent / target) if target else page
            headings = re.findall(r'^#+ (.+)$', linked.read_text(), flags=re.M)
            slugs = {_slug(h) for h in headings}
            assert anchor in slugs, f'{page.name}: no heading {anchor!r} in {linked.name}'


def test_the_repository_stands_alone():
    """No pointer to files or trackers a user of the repository does not have."""
    bad = re.compile(r'\.\./shared|REFERENCES\.md|[Ii]ssue #?\d+')
    pages = [
        ROOT / 'README.md',
        *(ROOT / 'docs').rglob('*.md'),
        *(ROOT / 'herding_ros').rglob('*.py'),
        *(ROOT / 'config').glob('*.yaml'),
        *(ROOT / 'experiments').glob('*'),
    ]
    hits = [
        f'{p.relative_to(ROOT)}: {m.group(0)}'
        for p in pages
        if p.is_file()
        for m in bad.finditer(p.read_text())
    ]
    assert not hits, hits


def test_readme_stays_short():
    assert len((ROOT / 'README.md').read_text().splitlines()) <= 250
