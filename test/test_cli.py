"""Every command line answers a bad argument with one line naming it and exit 2."""

import pytest

from herding_ros.nodes.herding_sim import main as herding_sim
from herding_ros.study.montecarlo import main as montecarlo
from herding_ros.study.oracle import main as oracle
from herding_ros.study.paired import main as compare


@pytest.mark.parametrize(
    'main,argv,named',
    [
        (montecarlo, ['--sheep', '0'], '--sheep'),
        (montecarlo, ['--runs', 'many'], '--runs'),
        (oracle, ['--study', 'x', '--horizon', '-1'], '--horizon'),
        (herding_sim, ['--bogus'], '--bogus'),
        (compare, ['a', '--tolerance', 'x'], '--tolerance'),
    ],
)
def test_a_bad_argument_is_one_line_naming_it_and_exit_2(capsys, main, argv, named):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and named in err and 'error' in err and 'usage' not in err
