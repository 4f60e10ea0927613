"""
What sim_node's hold for slow subscribers costs a lockstep graph, and what it saves a recorder.

sim_node (lockstep, ``point_mass:reach``, no scene), a base attribute_node and the
recorder (tests/recorder_stall.py), ``--rounds`` times with ``max_backlog_steps`` 800 (the
default) and 0 (never hold, the behaviour before) alternating, in the same invocation:

- running: ``--episodes`` episodes with the recorder running; the step rate from the recorded
  StepRewards' stamps (first to last), sim_node's holds and the recorder's lost messages;
- stopped: the recorder stopped (SIGSTOP) for ``--stop`` s after 20 steps; the steps
  sim_node published meanwhile, and what the bag lost.

Every line carries the 1-minute load average. Run it inside the environment, DDS on loopback:

    ./can-env --isolated python can_bringup/benchmarks/bench_backlog.py --rounds 3
"""

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

from recorder_stall import log_counts, StalledRun  # noqa: E402

SETTINGS = (800, 0)
"""max_backlog_steps of the two arms: the default, and never hold."""


def measure(tmp: pathlib.Path, backlog: int, episodes: int, stop_s: float) -> dict:
    """Run one graph (stopping the recorder for ``stop_s`` s unless 0); return its figures."""
    run = StalledRun(tmp, f'/backlog_{backlog}', episodes, '-p', f'max_backlog_steps:={backlog}')
    during = 0
    try:
        if stop_s:
            during = run.stall(lambda stopped_ns: time.time_ns() - stopped_ns > stop_s * 1e9,
                               f'a stop of {stop_s} s')
        else:
            run.probe(1)
        sim_log, rec_log = run.finish()
    finally:
        run.close()
    stamps = sorted(msg.stamp_ns for msg in run.recorded_rewards())
    span = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else float('nan')
    return {**log_counts(sim_log, rec_log), 'recorded': len(stamps),
            'rate': (len(stamps) - 1) / span, 'during': during}


def line(phase: str, backlog: int, r: dict) -> str:
    """One measured run as a line."""
    return (f'{phase:8} max_backlog_steps={backlog:3}: {r["steps"]} steps, {r["recorded"]} '
            f'rewards recorded, {r["rate"]:.0f} steps/s, holds {r["holds"]} ({r["held"]:.2f} s), '
            f'recorder lost {r["lost"]} of {r["published"]}'
            + (f', {r["during"]} steps while stopped' if phase == 'stopped' else '')
            + f'; load {os.getloadavg()[0]:.2f}')


def main() -> int:
    """Alternate the two settings ``--rounds`` times, running then stopped; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--episodes', type=int, default=30,
                        help='episodes of the running phase (100 steps at most each)')
    parser.add_argument('--stop', type=float, default=3.0,
                        help='how long the recorder is stopped in the stopped phase, s')
    args = parser.parse_args()
    print(f'load before: {os.getloadavg()[0]:.2f}', flush=True)
    rates: dict = {backlog: [] for backlog in SETTINGS}
    for round_ in range(args.rounds):
        for backlog in SETTINGS:
            with tempfile.TemporaryDirectory() as tmp:
                r = measure(pathlib.Path(tmp), backlog, args.episodes, 0.0)
            rates[backlog].append(r['rate'])
            print(f'round {round_} ' + line('running', backlog, r), flush=True)
        for backlog in SETTINGS:
            with tempfile.TemporaryDirectory() as tmp:
                r = measure(pathlib.Path(tmp), backlog, 20, args.stop)
            print(f'round {round_} ' + line('stopped', backlog, r), flush=True)
    held, free = (statistics.median(rates[b]) for b in SETTINGS)
    print(f'running, median step rate: {held:.0f} steps/s holding at {SETTINGS[0]}, {free:.0f} '
          f'never holding: ratio {held / free:.3f}; load after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
