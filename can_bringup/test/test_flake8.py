"""Lint can_bringup with flake8 and the ament configuration (as ros2/examples does)."""

import pathlib

from ament_flake8.main import main_with_errors
import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=[str(PACKAGE)])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
