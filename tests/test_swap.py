"""Swapping, inserting and removing modules in a running realtime graph; killing one."""

import pytest
import swap_scenario

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_swap_insert_remove_and_recover_from_a_killed_module(tmp_path):
    report = swap_scenario.run(tmp_path)
    print(report)
    # The timing figures (at most one fallback per swap at 50 Hz) come from
    # can_bringup/benchmarks/bench_swap.py on a quiet machine; here only what cannot flake:
    # every phase ran, the killed module made sim_node fall back at (nearly) every step, and
    # control came back once the replacement was up.
    # (After a SIGKILL, DDS can hold the graph for a moment while it gives up on the dead
    # process: the scenario counts the next steps, not seconds.)
    assert report.steady_steps > 0.8 * 2.0 * report.rate_hz
    assert report.kill_steps == report.rate_hz and report.kill_fallbacks == report.kill_steps
    assert report.recovery_steps == 2 * report.rate_hz
    assert report.after_recovery < 0.5 * report.recovery_steps, report


def test_make_before_break_lifecycle_swaps(tmp_path):
    fallbacks, steps, _, steady_steps = swap_scenario.run_lifecycle_swaps(tmp_path, swaps=2)
    print(fallbacks, steps)
    # The figure (<= 1 fallback per swap at 50 Hz, distribution over 20 swaps) comes from
    # can_bringup/benchmarks/bench_swap.py --lifecycle 20; here what cannot flake on a loaded
    # machine: both swaps ran through every transition and control stayed with the cascade.
    assert steady_steps > 0 and len(fallbacks) == 2
    assert all(f < 0.5 * s for f, s in zip(fallbacks, steps)), (fallbacks, steps)
