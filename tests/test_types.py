"""The type checker (mypy, pinned in requirements.txt) passes over every core module."""

import pathlib
import subprocess
import sys

import pytest
from test_imports import _is_core, MODULES

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_mypy_passes_over_the_core_modules():
    files = sorted(str(MODULES[name].relative_to(ROOT)) for name in MODULES if _is_core(name))
    assert len(files) > 30
    result = subprocess.run(
        [sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini',
         '--cache-dir', str(ROOT / '.mypy_cache'), *files],
        cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
