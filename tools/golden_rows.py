"""The golden study rows: a small grid per scenario family, its results.csv kept in
test/golden/ and compared byte for byte by test/test_golden.py.

    .venv/bin/python tools/golden_rows.py --check      # compare (what the test does)
    .venv/bin/python tools/golden_rows.py --write      # regenerate

Regenerate only in a commit that names the bug whose fix changes rows: any other
difference is a change of behaviour the redesign promised not to make.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from herding_ros.cli import OneLineParser
from herding_ros.study import montecarlo

GOLDEN = Path(__file__).resolve().parents[1] / 'test' / 'golden'
FAMILIES = ('adversarial', 'transit', 'two-zones', 'arena', 'recovery')
#: Two runs of 2 sheep against 1 and 2 dogs, every kind without a planner, 8 s each.
GRID = (
    '--sheep 2 --dogs 1,2 --runs 2 --collision on --seed 0 --controller paper,parked,practical '
    '--set duration=8 --workers 1 --no-progress'
).split()


#: The open-plane families' dogs get a cap, which the practical controller needs.
CAPPED = ('--set', 'dog_max_speed=1.0')


def rows(family: str) -> bytes:
    """results.csv of the golden grid of ``family``, run now."""
    extra = () if family in ('arena', 'recovery') else CAPPED
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / family
        code = montecarlo.main(['--scenario', family, *GRID, *extra, '--out', str(out)])
        if code:
            raise RuntimeError(f'the golden study of {family} exited {code}')
        return (out / 'results.csv').read_bytes()


def main(argv=None) -> int:
    p = OneLineParser(prog='golden_rows', description=__doc__.split('\n')[0])
    p.add_argument('--write', action='store_true', help='regenerate test/golden/')
    p.add_argument('--check', action='store_true', help='compare with test/golden/')
    p.add_argument('--families', default=','.join(FAMILIES))
    args = p.parse_args(argv)
    if args.write == args.check:
        p.error('give exactly one of --write and --check')
    differ = []
    for family in args.families.split(','):
        if family not in FAMILIES:
            p.error(f'--families: unknown family {family!r}; known: {", ".join(FAMILIES)}')
        now, path = rows(family), GOLDEN / f'{family}.csv'
        if args.write:
            GOLDEN.mkdir(parents=True, exist_ok=True)
            path.write_bytes(now)
        elif not path.exists() or path.read_bytes() != now:
            differ.append(family)
    for family in differ:
        print(f'golden rows of {family} differ from {GOLDEN / family}.csv')
    return 1 if differ else 0


if __name__ == '__main__':
    sys.exit(main())
