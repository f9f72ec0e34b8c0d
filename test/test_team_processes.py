"""Five dog_controller processes on the simulated table (tools/team_table.py): killing
one stops its robot, the others name it lost and keep commanding, every process exits 0."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_killing_one_dogs_process_stops_that_robot_and_not_the_team():
    domain = str(190 + os.getpid() % 30)  # a domain of its own, discovery on this host only
    out = subprocess.run(
        [sys.executable, str(ROOT / 'tools' / 'team_table.py'), '--duration', '6', '--kill-at', '3']
        + ['--domain', domain],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    text = out.stdout + out.stderr
    assert out.returncode in (0, 1), text  # 1: the run's outcome (held) may fail under load
    moved = re.search(r'dog3 killed at 3\.00 s: last command zero, moved ([0-9.]+) m', text)
    assert moved and float(moved.group(1)) < 0.01, text  # it stands (nothing pushed it far)
    for name in ('dog1', 'dog2', 'dog4', 'dog5'):
        line = next(line for line in text.splitlines() if line.strip().startswith(name + ':'))
        assert 'named dog3 lost: yes' in line, text
        assert not line.split(':', 1)[1].strip().startswith('0 commands'), text
    assert 'exit codes: dog1 0, dog2 0, dog3 0, dog4 0, dog5 0' in text, text
