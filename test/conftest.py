"""Shared test setup: keep DDS traffic on this machine, cache compiled code per session."""

import os
import sys
from pathlib import Path

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'  # single-process tests: no traffic leaves
os.environ['ROS_DOMAIN_ID'] = str(40 + os.getpid() % 20)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


@pytest.fixture
def ros():
    """A fresh ROS context, executor and harness node on simulated time (ros_helpers)."""
    from ros_helpers import RosHarness

    h = RosHarness()
    yield h
    h.close()
