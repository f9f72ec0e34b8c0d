"""What tools/team_effort.py and tools/team_losses.py share: a study's runs of a team kind
and of its baseline kind, paired on the same seed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from herding_ros.study.results import read_rows


def paired_runs(tool: str, description: str, argv=None):
    """Read ``STUDY_DIR [--kind] [--baseline]``; (args, the kind's rows, the pairs
    {(scenario, collision, n_sheep, n_dogs, run): (kind row, baseline row)}), or 2 after
    one line on stderr (an unreadable results.csv, or no run of both kinds)."""
    p = argparse.ArgumentParser(prog=tool, description=description)
    p.add_argument('study', type=Path)
    p.add_argument('--kind', default='distributed')
    p.add_argument('--baseline', default='paper')
    args = p.parse_args(argv)
    try:
        rows = read_rows(args.study / 'results.csv')
    except (OSError, ValueError) as exc:
        print(f'{tool}: cannot read {args.study / "results.csv"}: {exc}', file=sys.stderr)
        return 2
    runs: dict = {args.kind: {}, args.baseline: {}}
    for r in rows:
        if r['controller'] in runs:
            key = (r.get('scenario'), r['collision'], r['n_sheep'], r['n_dogs'], r['run'])
            runs[r['controller']][key] = r
    kind, base = runs[args.kind], runs[args.baseline]
    pairs = {key: (kind[key], base[key]) for key in sorted(kind) if key in base}
    if not pairs:
        print(f'{tool}: no run of both {args.kind} and {args.baseline}', file=sys.stderr)
        return 2
    return args, list(kind.values()), pairs
