"""The docs say what the code does: the vocabulary table is generated, links resolve."""

import re
import subprocess
import sys
from pathlib import Path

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


def test_every_setting_is_in_exactly_one_group():
    """The vocabulary lists the settings by group, so no field may be left out or doubled."""
    import dataclasses

    from herding_ros.control.registry import ControlSpec
    from herding_ros.sim.scenario import Scenario

    for cls in (ControlSpec, Scenario):
        grouped = [name for names in cls.GROUPS.values() for name in names]
        assert sorted(grouped) == sorted(f.name for f in dataclasses.fields(cls)), cls
    spec = Scenario(sheep=[[1.0, 0.0]], dogs=[[0.0, 1.0]])
    assert spec.group('sensing') == {k: getattr(spec, k) for k in Scenario.GROUPS['sensing']}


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
