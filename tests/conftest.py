"""Shared fixtures of the cross-package tests; refuses to run ROS tests off loopback."""

import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))


def pytest_sessionstart(session):
    """Stop at once when DDS could leave the machine (tests must run through ./test.sh)."""
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        pytest.exit('ROS_AUTOMATIC_DISCOVERY_RANGE is not LOCALHOST: run the tests with ./test.sh',
                    returncode=3)


@pytest.fixture
def repo_root() -> pathlib.Path:
    """Return the repository's root folder."""
    return ROOT
