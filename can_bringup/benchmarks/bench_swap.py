"""
Count the control steps that fall back while modules are swapped in a 50 Hz realtime graph.

Runs tests/swap_scenario.py ``--repeat`` times and prints, per phase, the fallbacks seen in a
1.5 s window around the swap (target: at most one per swap), next to the steady-state count of
the same run. Run it inside the environment, DDS on loopback:

    ./can-env --isolated python can_bringup/benchmarks/bench_swap.py --repeat 3
    ./can-env --isolated python can_bringup/benchmarks/bench_swap.py --lifecycle 20

``--lifecycle N`` measures N make-before-break swaps through the modules' lifecycle (the
README's procedure) and prints the fallbacks of each swap and their distribution.
"""

import argparse
import collections
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

import swap_scenario  # noqa: E402


def main() -> int:
    """Run the scenario and print one line per repetition."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--lifecycle', type=int, default=0, metavar='N',
                        help='instead: N make-before-break lifecycle swaps (README procedure)')
    args = parser.parse_args()
    if args.lifecycle:
        return lifecycle(args.lifecycle, args.rate)
    print(f'rate {args.rate} Hz; fallbacks per phase (window 1.5 s, steady 2 s)')
    print('run steady/steps replace insert remove | kill/steps recovered/steps')
    for run in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            r = swap_scenario.run(pathlib.Path(tmp), rate_hz=args.rate)
        print(f'{run} {r.steady}/{r.steady_steps} {r.replace} {r.insert} {r.remove} | '
              f'{r.kill_fallbacks}/{r.kill_steps} {r.after_recovery}/{r.recovery_steps}',
              flush=True)
    return 0


def lifecycle(swaps: int, rate: float) -> int:
    """Run ``swaps`` lifecycle swaps and print the distribution of fallbacks per swap."""
    print(f'rate {rate} Hz; {swaps} make-before-break lifecycle swaps (activate new, move '
          "sim_node's action_topic, deactivate + stop old; window until 1 s after)", flush=True)
    print(f'load before: {os.getloadavg()[0]:.2f}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        phases: list = []
        fallbacks, steps, steady, steady_steps = swap_scenario.run_lifecycle_swaps(
            pathlib.Path(tmp), swaps, rate_hz=rate, phases=phases)
    print('fallbacks per swap:', ' '.join(map(str, fallbacks)))
    print('steps per window:  ', ' '.join(map(str, steps)))
    totals = collections.Counter()
    for swap in phases:
        totals.update(swap)
    print('fallbacks by phase (all swaps):', ', '.join(f'{k} {v}' for k, v in totals.items()))
    counts = collections.Counter(fallbacks)
    print('distribution:', ', '.join(f'{n} fallback(s): {counts[n]} swaps'
                                     for n in sorted(counts)))
    print(f'swaps with <= 1 fallback: {sum(f <= 1 for f in fallbacks)}/{swaps}; '
          f'max {max(fallbacks)}; steady state {steady}/{steady_steps} steps fell back')
    print(f'load after: {os.getloadavg()[0]:.2f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
