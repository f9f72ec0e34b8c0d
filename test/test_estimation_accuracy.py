"""tools/estimation_accuracy.py: the estimation target's figures, and its bad arguments."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    'estimation_accuracy', ROOT / 'tools' / 'estimation_accuracy.py'
)
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)


def test_a_short_study_prints_its_frames_and_distribution(capsys):
    assert tool.main(['--runs', '2', '--seconds', '1', '--frames', '7', '--sheep', '3']) == 0
    out = capsys.readouterr().out
    assert out.startswith('2 runs, 1 s each, 7-frame fit: worst gain error median ')
    assert 'within 5 % in ' in out and out.rstrip().endswith('of 2')


def test_bad_arguments_exit_2_with_one_line_naming_them(capsys):
    bad = [
        ['--frames', '4'],
        ['--sheep', '0'],
        ['--noise', '-1'],
        ['--runs', '0'],
        ['--gain-scale', 'x'],
    ]
    for argv in bad:
        assert tool.main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(bad) and all(line.startswith('estimation_accuracy: ') for line in err)
    assert 'frames' in err[0] and 'sheep' in err[1] and 'noise' in err[2] and 'runs' in err[3]
    assert 'gain-scale' in err[4]
