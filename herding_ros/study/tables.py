"""The study's tables in the paper's layout (markdown), controllers side by side."""

from __future__ import annotations

import numpy as np

from herding_ros.control.registry import KINDS
from herding_ros.study.families import MODELS
from herding_ros.study.results import CONTACT_RUNS, GRAZE, paper_value, variant


def _comparison_lines(cells: dict, controllers: list[str], col: bool) -> list[str]:
    """Cell-by-cell counts (practical against each other controller) and dog effort."""
    lines = []
    grid = sorted({(n, m) for (_, c, n, m) in cells if c == col})
    if 'practical' in controllers:
        for other in (c for c in controllers if c != 'practical'):
            tally = {'better': 0, 'equal': 0, 'worse': 0, 'close': 0}
            for n, m in grid:
                a, b = cells.get(('practical', col, n, m)), cells.get((other, col, n, m))
                if a and b:
                    d = a['success_rate'] - b['success_rate']
                    tally['better' if d > 0 else 'worse' if d < 0 else 'equal'] += 1
                    tally['close'] += abs(d) <= 2.0
            lines.append(
                f'practical against {other}: better in {tally["better"]} cells, '
                f'equal in {tally["equal"]}, worse in {tally["worse"]}; within 2 '
                f'points in {tally["close"]}.'
            )
        ok = sum(
            1
            for n, m in grid
            if cells.get(('practical', col, n, m))
            and cells[('practical', col, n, m)]['success_rate'] >= 95.0
        )
        lines.append(f'practical at or above 95 % in {ok} of {len(grid)} cells.')
    effort = []
    for ctrl in controllers:
        dist = [
            cells[k]['mean_dog_distance']
            for k in cells
            if k[0] == ctrl and k[1] == col and cells[k]['mean_dog_distance'] is not None
        ]
        if dist:
            effort.append(f'{ctrl} {np.mean(dist):.2f} m')
    if effort:
        lines.append(
            'Dog effort (distance driven per dog per run, mean over cells): '
            + ', '.join(effort)
            + '.'
        )
    return lines + [''] if lines else []


def _head_start_lines(cells: dict, controllers: list[str], col: bool, sheep, dogs) -> list[str]:
    """Success split by the dogs' head start (head_start.py): totals, then a table per cell."""
    parts, counts = [], None
    for ctrl in controllers:
        sel = [c for k, c in cells.items() if k[0] == ctrl and k[1] == col]
        tot = {
            k: sum(c.get(k, 0) for c in sel)
            for k in ('ahead', 'ahead_success', 'behind', 'behind_success')
        }
        if not tot['ahead'] + tot['behind']:
            continue
        counts = counts or tot
        parts.append(f'{ctrl} {tot["ahead_success"]} / {tot["behind_success"]}')
    if not parts:
        return []
    lines = [
        f"Dogs' head start (can the nearest dog, at full speed, reach the point where the "
        f'undisturbed flock first breaches before it does? `head_start.py`): yes in '
        f'{counts["ahead"]} runs, no in {counts["behind"]}.  Runs won, yes / no: '
        + ', '.join(parts)
        + '.',
        '',
        'Runs per cell where some dog can get there first, then how many of those each '
        'controller won (' + ' / '.join(controllers) + '):',
        '',
    ]

    def entry(n, m):
        vals = [cells.get((c, col, n, m)) for c in controllers]
        first = next((v for v in vals if v), None)
        return (
            '-'
            if first is None
            else f'{first.get("ahead", 0)}: '
            + ' / '.join(str(v.get('ahead_success', 0)) if v else '-' for v in vals)
        )

    return lines + grid(sheep, dogs, entry) + ['']


def variants(summary: dict) -> list[str]:
    """The table columns (``results.variant``) in registry order, then model order."""
    order = {
        variant(c): (list(KINDS).index(c['controller']), MODELS.index(c.get('model') or 'known'))
        for c in summary['cells']
    }
    return sorted(order, key=order.get)


def grid(sheep, dogs, entry) -> list[str]:
    """A markdown table in the paper's layout: sheep down, dogs across, ``entry(n, m)`` text."""
    lines = [
        '| N_S \\ N_D | ' + ' | '.join(str(m) for m in dogs) + ' |',
        '|---|' + '---|' * len(dogs),
    ]
    for n in sheep:
        lines.append(f'| **{n}** | ' + ' | '.join(entry(n, m) for m in dogs) + ' |')
    return lines


def _contact_lines(summary: dict, controllers, col: bool) -> list[str]:
    """Runs with at least one contact per pair class and variant (robot bodies only)."""
    out = []
    for ctrl in controllers:
        sel = [c for c in summary['cells'] if c['collision'] == col and variant(c) == ctrl]
        counts = {k: sum(c.get(f'{k}_runs', 0) for c in sel) for k in CONTACT_RUNS}
        if any(counts.values()):
            runs = sum(c['runs'] for c in sel)
            out.append(
                f'{ctrl}: runs with a body contact, of {runs}: '
                + ', '.join(f'{k[9:].replace("_", "-")} {v}' for k, v in counts.items())
                + '.'
            )
    return out + [''] if out else out


def tables_markdown(summary: dict, sheep, dogs, family: str, command: str) -> str:
    """The paper's table layout: one table per collision setting, controllers side by side.

    Each entry reads ``ours`` per controller, then ``(paper)`` where the paper has a value.
    """
    cells = {(variant(c), c['collision'], c['n_sheep'], c['n_dogs']): c for c in summary['cells']}
    controllers = variants(summary)
    lines = [f'Scenario family: `{family}`.  Command: `{command}`', '']
    for col in sorted({c[1] for c in cells}):
        label = 'Table II (with collision avoidance)' if col else 'Table I (no collision avoidance)'
        lines.append(
            f'### {label}: success % as '
            + ' / '.join(controllers)
            + (' (paper)' if family == 'adversarial' else '')
        )
        lines.append('')

        def entry(n, m, col=col):
            vals = [cells.get((c, col, n, m)) for c in controllers]
            text = ' / '.join(f'{v["success_rate"]:.0f}' if v else '-' for v in vals)
            pv = paper_value(col, n, m)
            return text + (f' ({pv})' if family == 'adversarial' and pv is not None else '')

        lines.extend(grid(sheep, dogs, entry))
        lines.append('')
        for ctrl in controllers:
            sel = [c for c in summary['cells'] if c['collision'] == col and variant(c) == ctrl]
            failed = sum(c['runs'] * (100 - c['success_rate']) / 100 for c in sel)
            grazed = sum(c['runs'] * c.get('graze_rate', 0) / 100 for c in sel)
            if failed:
                lines.append(
                    f'{ctrl}: {failed:.0f} failed runs, of which {grazed:.0f} are grazes '
                    f'(deepest breach < {GRAZE * 1e3:g} mm).'
                )
        lines.append('')
        lines.extend(_comparison_lines(cells, controllers, col))
        lines.extend(_head_start_lines(cells, controllers, col, sheep, dogs))
        collided = [
            c for c in summary['cells'] if c['collision'] == col and c['collision_rate'] > 0
        ]
        if collided:
            lines.append(
                'Cells with collisions (% of runs; robots: a dog touched a dog, a sheep '
                'or a wall; points: a dog within R_S of a sheep): '
                + ', '.join(
                    f'{variant(c)} {c["n_sheep"]}v{c["n_dogs"]}: {c["collision_rate"]:.0f}'
                    for c in collided
                )
            )
            lines.append('')
        lines.extend(_contact_lines(summary, controllers, col))
    return '\n'.join(lines)
