"""herding_compare: two variants paired run by run, the interval, the verdicts, bad input."""

import csv
import math

import pytest

from herding_ros.study.paired import PairedCell, main, paired_cells
from herding_ros.study.results import COLUMNS


def _study(path, runs):
    """runs: (controller, model, n_sheep, n_dogs, seed, success) rows."""
    path.mkdir()
    with open(path / 'results.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for i, (ctrl, model, n, m, seed, ok) in enumerate(runs):
            w.writerow(
                {
                    'scenario': 'transit',
                    'controller': ctrl,
                    'model': model,
                    'n_sheep': n,
                    'n_dogs': m,
                    'collision': True,
                    'run': i,
                    'seed': seed,
                    'success': ok,
                    'collided': False,
                    'error': '',
                }
            )
    return path


def test_the_difference_and_its_interval_come_from_the_discordant_runs():
    cell = PairedCell(
        6, 2, pairs=200, baseline_wins=44, candidate_wins=37, baseline_only=10, candidate_only=3
    )
    assert cell.difference == pytest.approx(-3.5)
    b, c, n = 10, 3, 200
    expected = 100 * 1.959964 * math.sqrt(b + c - (c - b) ** 2 / n) / n
    assert cell.half_width == pytest.approx(expected)
    assert cell.half_width == pytest.approx(3.5, abs=0.01)
    assert cell.verdict(2.0) == 'unresolved'  # -3.5 +- 3.5: neither within nor below
    assert cell.verdict(4.0) == 'within'
    clear = PairedCell(1, 1, 200, 100, 80, 25, 5)  # -10 +- 4.3
    assert clear.verdict(2.0) == 'below'
    assert PairedCell(1, 1, 200, 80, 100, 5, 25).verdict(2.0) == 'above'
    assert PairedCell(1, 1, 10, 5, 5, 0, 0).half_width == 0.0


def test_runs_pair_by_cell_and_seed_only_where_both_variants_ran():
    base = {('transit', 2, 2, True, s): ok for s, ok in ((1, True), (2, True), (3, False))}
    base[('transit', 4, 2, True, 9)] = False
    cand = {
        ('transit', 2, 2, True, s): ok for s, ok in ((1, False), (2, True), (3, True), (7, True))
    }
    cells = paired_cells(base, cand)
    assert cells == [PairedCell(2, 2, 3, 2, 2, 1, 1)]


def test_the_cli_prints_the_table_of_two_variants_of_one_study(tmp_path, capsys):
    runs = [('practical', 'known', 2, 2, s, s % 2 == 0) for s in range(10)]
    runs += [('practical', 'adaptive', 2, 2, s, s % 3 == 0) for s in range(10)]
    study = _study(tmp_path / 's', runs)
    assert main([str(study), '--baseline', 'practical', '--candidate', 'practical-adaptive']) == 0
    out = capsys.readouterr().out
    # known wins 0 2 4 6 8, adaptive 0 3 6 9: known only 2 4 8, adaptive only 3 9
    assert '| 2 v 2 | 10 | 50.0 | 40.0 | -10.0 |' in out
    assert '| 3 | 2 |' in out and 'pooled -10.00 points' in out


def test_two_studies_of_one_variant_each_need_no_names(tmp_path, capsys):
    a = _study(tmp_path / 'a', [('practical', 'known', 2, 4, s, True) for s in range(4)])
    b = _study(tmp_path / 'b', [('predictive', 'known', 2, 4, s, s > 0) for s in range(4)])
    assert main([str(a), str(b)]) == 0
    assert '| 2 v 4 | 4 | 100.0 | 75.0 | -25.0 |' in capsys.readouterr().out


@pytest.mark.parametrize(
    'extra,match',
    [
        ([], "holds variants ['practical', 'practical-adaptive']: name one"),
        (['--baseline', 'paper'], "has no variant 'paper'"),
        (['--baseline', 'practical', '--candidate', 'practical'], 'the same variant'),
        (
            ['--baseline', 'practical', '--candidate', 'practical-adaptive', '--tolerance', '-1'],
            '--tolerance must be finite',
        ),
        (
            ['--baseline', 'practical', '--candidate', 'practical-adaptive', '--tolerance', 'nan'],
            '--tolerance must be finite',
        ),
    ],
)
def test_bad_arguments_exit_2_with_one_line_naming_them(tmp_path, capsys, extra, match):
    runs = [('practical', m, 2, 2, 1, True) for m in ('known', 'adaptive')]
    study = _study(tmp_path / 's', runs)
    with pytest.raises(SystemExit) as exc:
        main([str(study), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert match in err and err.count('\n') == 1


def test_a_missing_study_or_no_shared_run_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path / 'nowhere')])
    assert exc.value.code == 2 and 'has no results.csv' in capsys.readouterr().err
    a = _study(tmp_path / 'a', [('practical', 'known', 2, 2, 1, True)])
    b = _study(tmp_path / 'b', [('practical', 'known', 2, 2, 2, True)])
    with pytest.raises(SystemExit) as exc:
        main([str(a), str(b)])
    assert exc.value.code == 2 and 'share no run' in capsys.readouterr().err
