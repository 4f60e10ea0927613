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

With ``--hold-up S``: instead, realtime floods of the obstacle module's upstream during which
that module's process is stopped (SIGSTOP) for S s, ``--runs`` times with the stack's Fast DDS
profile (can_ros.dds_profile: 50 ms writer heartbeat) and as many with a profile of the user's
that restores Fast DDS's default 3 s heartbeat, alternating; it prints the steps lost beyond
the hold-up's own in each run and the medians of both.
"""

import argparse
import os
import pathlib
import statistics
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

import flood_scenario  # noqa: E402

DEFAULT_HEARTBEAT_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="fast_dds_default_heartbeat" is_default_profile="true">
    <times><heartbeatPeriod><sec>3</sec><nanosec>0</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""
"""A user's profile with Fast DDS's default writer heartbeat (3 s): the baseline arm."""


def hold_up_runs(args: argparse.Namespace) -> None:
    """Run the hold-up floods of both arms, alternating; print each run and the medians."""
    print('arm | run | fallbacks/steps during the flood | held up s | beyond the hold-up '
          '| load')
    with tempfile.TemporaryDirectory() as tmp:
        default = pathlib.Path(tmp) / 'default_heartbeat.xml'
        default.write_text(DEFAULT_HEARTBEAT_PROFILE)
        arms = {'stack profile, 50 ms heartbeat': None,
                'Fast DDS default, 3 s heartbeat': str(default)}
        beyond: dict[str, list[float]] = {arm: [] for arm in arms}
        saved = os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
        try:
            for run in range(args.runs):
                for i, (arm, profile) in enumerate(arms.items()):
                    if profile is None:  # each node points Fast DDS at the stack's profile
                        os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
                    else:
                        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
                    r = flood_scenario.run(
                        pathlib.Path(tmp) / f'run{run}_arm{i}', 'realtime', ('upstream',),
                        'mixed', args.rate, args.duration, baseline=1.0,
                        hold_up=('obstacle', args.hold_up))
                    lost = r.fallbacks - r.held_up * flood_scenario.RATE_HZ
                    beyond[arm].append(lost)
                    print(f'{arm} | {run + 1} | {r.fallbacks}/{r.steps} | {r.held_up:.2f} | '
                          f'{lost:.0f} steps | {os.getloadavg()[0]:.2f}', flush=True)
        finally:
            os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
            if saved is not None:
                os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = saved
    medians = [statistics.median(values) for values in beyond.values()]
    for arm, median in zip(beyond, medians):
        print(f'{arm}: median {median:.0f} steps lost beyond the hold-up ({args.runs} runs)')
    ratio = f' ({medians[1] / medians[0]:.1f}x)' if medians[0] > 0 else ''
    print(f'the default heartbeat loses {medians[1] - medians[0]:.0f} steps more{ratio}')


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
    parser.add_argument('--hold-up', type=float, default=0.0, metavar='S',
                        help='stop the obstacle module S s during realtime upstream floods, '
                             'with and without the stack profile (see above)')
    parser.add_argument('--runs', type=int, default=5, help='hold-up runs of each arm')
    args = parser.parse_args()
    if args.hold_up < 0 or args.runs < 1:
        parser.error('--hold-up must be >= 0 and --runs >= 1')
    print(f'load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} on '
          f'{os.cpu_count()} cores; flood {args.rate:.0f}/s for {args.duration} s')
    if args.hold_up:
        hold_up_runs(args)
        print(f'load average after {os.getloadavg()[0]:.2f}')
        return 0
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
