"""
Flood each action topic of a healthy 50 Hz chain with bad messages; print what it costs.

Runs tests/flood_scenario.py for every mode (lockstep, realtime) x target (sim_node's action
topic, the obstacle module's upstream) x kind (wrong step, NaN, wrong size) asked for, and
prints one line each: the steps and fallbacks before and during the flood, the flood rate
reached, the messages sent and the ones the flooded node counted as rejected, and the single
far-ahead messages (step + 1000) that cost the step in progress. Target (issue 14): at
>= 2 kHz, <= 1 % of the steps lost and every rejected message counted. Run it inside the
environment, DDS on loopback:

    ./can-env python can_bringup/benchmarks/bench_flood.py --rate 2500 --duration 10
"""

import argparse
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

import flood_scenario  # noqa: E402


def main() -> int:
    """Run the floods and print one line each."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--modes', nargs='+', default=['lockstep', 'realtime'])
    parser.add_argument('--targets', nargs='+', default=['sim', 'upstream'])
    parser.add_argument('--kinds', nargs='+', default=['wrong_step', 'nan', 'wrong_size'])
    parser.add_argument('--rate', type=float, default=2500.0, help='flood messages/s')
    parser.add_argument('--duration', type=float, default=10.0, help='flood length, s')
    parser.add_argument('--far-ahead', type=int, default=6,
                        help='single step+1000 messages on the upstream after each flood')
    args = parser.parse_args()
    print(f'load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} on '
          f'{os.cpu_count()} cores; flood {args.rate:.0f}/s for {args.duration} s')
    print('mode target kind | before: fallbacks/steps | flood: fallbacks/steps lost% '
          '| rate/s sent counted | far-ahead lost/sent | flooded node counters')
    for mode in args.modes:
        for target in args.targets:
            for kind in args.kinds:
                with tempfile.TemporaryDirectory() as tmp:
                    r = flood_scenario.run(pathlib.Path(tmp), mode, (target,), kind, args.rate,
                                           args.duration, far_ahead=args.far_ahead)
                print(f'{mode} {target} {kind} | {r.baseline_fallbacks}/{r.baseline_steps} | '
                      f'{r.fallbacks}/{r.steps} {100 * r.lost_fraction:.2f}% | '
                      f'{r.sent_rate:.0f} {r.sent[target]} {r.counted.get(target, 0)} | '
                      f'{r.far_ahead_lost}/{r.far_ahead} | {r.summaries.get(target, "")}',
                      flush=True)
    print(f'load average after {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
