"""Lint the repository's own scripts and tests with the ament linters."""

import pathlib

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PATHS = [str(ROOT / 'tests'), str(ROOT / 'tools'), str(ROOT / 'conftest.py')]


@pytest.mark.linter
@pytest.mark.flake8
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    assert pep257_main(argv=PATHS) == 0, 'Found code style errors / warnings'
