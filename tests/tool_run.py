"""Run one of the repository's tools/*.py scripts as a user would, in a fresh interpreter."""

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run_tool(tool: pathlib.Path, *args: str, timeout: float = 300):
    """Run ``tool`` with ``args`` from the repository root; return the CompletedProcess."""
    return subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)
