"""
Count the control steps that fall back while modules are swapped in a 50 Hz realtime graph.

Runs tests/swap_scenario.py ``--repeat`` times and prints, per phase, the fallbacks seen in a
1.5 s window around the swap (target: at most one per swap), next to the steady-state count of
the same run. Run it inside the environment, DDS on loopback:

    ./can-env --isolated python can_bringup/benchmarks/bench_swap.py --repeat 3
"""

import argparse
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
    args = parser.parse_args()
    print(f'rate {args.rate} Hz; fallbacks per phase (window 1.5 s, steady 2 s)')
    print('run steady/steps replace insert remove | kill/steps recovered/steps')
    for run in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            r = swap_scenario.run(pathlib.Path(tmp), rate_hz=args.rate)
        print(f'{run} {r.steady}/{r.steady_steps} {r.replace} {r.insert} {r.remove} | '
              f'{r.kill_fallbacks}/{r.kill_steps} {r.after_recovery}/{r.recovery_steps}',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
