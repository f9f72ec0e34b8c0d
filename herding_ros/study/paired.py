"""Paired comparison of two controller variants run on the same seeds, cell by cell.

Two variants of one study meet the same flocks run by run (the run's seed fixes the
layout and, with ``--model-error``, the true sheep), so their success rates are best
compared pair by pair: only the runs one wins and the other loses (discordant runs)
carry information about the difference.  With b runs won by the baseline only and c
by the candidate only, out of n pairs, the difference is d = (c - b) / n and its
standard error sqrt(b + c - (c - b)^2 / n) / n (the paired, McNemar-style Wald
interval).  That error is what a per-cell target such as "within 2 points" has to be
read against: 13 discordant runs of 200 give +-3.5 points at 95 %, so two equally
good controllers differ by more than 2 points in some cells of a 5 x 5 grid.

    herding_compare BASELINE_STUDY [CANDIDATE_STUDY] --baseline practical
                    --candidate practical-adaptive [--tolerance 2]

Variants are named as in the study's tables (``practical``, ``practical-adaptive``,
``predictive``...); a study directory holding one variant needs no name.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from herding_ros.cli import OneLineParser
from herding_ros.study.results import iter_rows, variant

#: The two-sided 95 % normal quantile.
Z95 = 1.959964


@dataclass(frozen=True)
class PairedCell:
    """One cell's paired outcome: pairs, wins of each, discordant counts."""

    n_sheep: int
    n_dogs: int
    pairs: int
    baseline_wins: int
    candidate_wins: int
    baseline_only: int
    candidate_only: int

    @property
    def difference(self) -> float:
        """Candidate minus baseline success [percentage points]."""
        return 100.0 * (self.candidate_only - self.baseline_only) / self.pairs

    @property
    def half_width(self) -> float:
        """Half the 95 % interval of ``difference`` [points] (paired Wald)."""
        b, c, n = self.baseline_only, self.candidate_only, self.pairs
        return 100.0 * Z95 * math.sqrt(max(b + c - (c - b) ** 2 / n, 0.0)) / n

    def verdict(self, tolerance: float) -> str:
        """'below' when the interval lies wholly under -tolerance, 'above' over it,
        'within' when the estimate is no more than tolerance below, else 'unresolved'."""
        d, w = self.difference, self.half_width
        if d + w < -tolerance:
            return 'below'
        if d - w > tolerance:
            return 'above'
        return 'within' if d >= -tolerance - 1e-9 else 'unresolved'


def _variants(path: Path) -> dict[str, dict]:
    """{variant: {(scenario, n, m, collision, seed): success}} of one study, read once."""
    results = path / 'results.csv'
    if not results.is_file():
        raise ValueError(f'{path} has no results.csv')
    by_variant: dict[str, dict] = {}
    for row in iter_rows(results):
        if row.get('error'):
            continue  # a failed run is no outcome to pair
        key = (row['scenario'], row['n_sheep'], row['n_dogs'], row['collision'], row['seed'])
        by_variant.setdefault(variant(row), {})[key] = bool(row['success'])
    return by_variant


def _pick(path: Path, by_variant: dict[str, dict], name: str | None) -> tuple[str, dict]:
    """(variant, its runs): the one named, or the study's only one."""
    if name is None:
        if len(by_variant) != 1:
            raise ValueError(f'{path} holds variants {sorted(by_variant)}: name one')
        name = next(iter(by_variant))
    if name not in by_variant:
        raise ValueError(f'{path} has no variant {name!r} (it has {sorted(by_variant)})')
    return name, by_variant[name]


def paired_cells(baseline: dict, candidate: dict) -> list[PairedCell]:
    """Cells of the runs both variants ran, in (n_sheep, n_dogs) order."""
    cells: dict[tuple[int, int], list[int]] = {}
    for key in baseline.keys() & candidate.keys():
        a, b = baseline[key], candidate[key]
        c = cells.setdefault((key[1], key[2]), [0, 0, 0, 0, 0])
        c[0] += 1
        c[1] += a
        c[2] += b
        c[3] += a and not b
        c[4] += b and not a
    return [PairedCell(n, m, *v) for (n, m), v in sorted(cells.items())]


def markdown(cells: list[PairedCell], names: tuple[str, str], tolerance: float) -> str:
    """The per-cell table and a summary line."""
    base, cand = names
    lines = [
        f'| cell | pairs | {base} % | {cand} % | difference (points) | 95 % interval | '
        f'{base} only | {cand} only | verdict |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    verdicts = [c.verdict(tolerance) for c in cells]
    for c, verdict in zip(cells, verdicts):
        lines.append(
            f'| {c.n_sheep} v {c.n_dogs} | {c.pairs} | '
            f'{100 * c.baseline_wins / c.pairs:.1f} | '
            f'{100 * c.candidate_wins / c.pairs:.1f} | {c.difference:+.1f} | '
            f'{c.difference - c.half_width:+.1f} .. {c.difference + c.half_width:+.1f}'
            f' | {c.baseline_only} | {c.candidate_only} | {verdict} |'
        )
    pooled = PairedCell(
        0,
        0,
        sum(c.pairs for c in cells),
        sum(c.baseline_wins for c in cells),
        sum(c.candidate_wins for c in cells),
        sum(c.baseline_only for c in cells),
        sum(c.candidate_only for c in cells),
    )
    lines += [
        '',
        f'{len(cells)} cells, tolerance {tolerance:g} points: within '
        f'{verdicts.count("within") + verdicts.count("above")}, above '
        f'{verdicts.count("above")}, unresolved {verdicts.count("unresolved")}, '
        f'below {verdicts.count("below")}; pooled {pooled.difference:+.2f} points '
        f'({pooled.difference - pooled.half_width:+.2f} .. '
        f'{pooled.difference + pooled.half_width:+.2f}) over {pooled.pairs} pairs',
    ]
    return '\n'.join(lines) + '\n'


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='herding_compare', description=__doc__.split('\n\n')[0])
    p.add_argument('baseline_study', type=Path)
    p.add_argument(
        'candidate_study',
        type=Path,
        nargs='?',
        help='default: the baseline study (two variants of one study)',
    )
    p.add_argument('--baseline', default=None, help='baseline variant, as in tables.md')
    p.add_argument('--candidate', default=None, help='candidate variant, as in tables.md')
    p.add_argument(
        '--tolerance',
        type=float,
        default=2.0,
        help='points the candidate may fall below the baseline (default 2)',
    )
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        parser.error(f'--tolerance must be finite and >= 0, got {args.tolerance!r}')
    other = args.candidate_study or args.baseline_study
    try:
        studies = {path: _variants(path) for path in {args.baseline_study, other}}
        base_name, base = _pick(args.baseline_study, studies[args.baseline_study], args.baseline)
        cand_name, cand = _pick(other, studies[other], args.candidate)
    except (OSError, ValueError) as exc:
        parser.error(str(exc))
    if (args.baseline_study, base_name) == (other, cand_name):
        parser.error(f'baseline and candidate are the same variant {base_name!r}')
    cells = paired_cells(base, cand)
    if not cells:
        parser.error('the two variants share no run (same scenario, cell and seed)')
    sys.stdout.write(markdown(cells, (base_name, cand_name), args.tolerance))
    return 0


if __name__ == '__main__':
    sys.exit(main())
