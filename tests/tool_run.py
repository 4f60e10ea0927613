"""Run one of the repository's tools/*.py scripts as a user would, in a fresh interpreter."""

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run_tool(tool: pathlib.Path, *args: str, timeout: float = 300):
    """Run ``tool`` with ``args`` from the repository root; return the CompletedProcess."""
    return subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def evaluate_as_can_evaluate(task: str, modules: list[str], episodes: int, seed: int, runs: dict):
    """
    Evaluate ``modules`` on ``task`` as can_evaluate does; check a tool's per-episode ``runs``.

    The one-module diagnosis tools (tools/module_tool.py) must run can_evaluate's episodes: their
    ``clean`` and ``reached`` shares are its clean success and success rates. Returns the
    evaluation, for the tool's counts to be checked against.
    """
    sys.path.insert(0, str(ROOT / 'tools'))
    import can_sim
    from can_policy.cli.evaluate import evaluate
    from mixed_cascade import build_cascade
    result = evaluate(build_cascade(task, modules), can_sim.make_env, task, episodes, seed=seed)
    assert runs['clean'].mean() == result.clean_success_rate
    assert runs['reached'].mean() == result.success_rate
    return result
