"""
Fallbacks of the cascade split across hosts at 50 Hz realtime, per host layout and discovery.

The hosts are network namespaces on this machine (tests/hosts.py: separate subnets behind a
router, so discovery crosses hosts only through the discovery server or the static peers).
Each run is sim_node in realtime mode, the base and four attribute modules (random weights of
the shipped size) and the recorder, placed on 1, 2 or 3 hosts as in tests/test_hosts.py; after
the chain is up and a warm-up, it counts for ``--duration`` s the steps whose StepReward says
``fallback`` (the action did not arrive before the next tick), from the recorder's bag.

Needs root (network namespaces). Run it inside the environment:

    ./can-env python can_bringup/benchmarks/bench_hosts.py --duration 60
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

from can_bringup.graph import cascade  # noqa: E402
from can_policy.offline.bag_transitions import decoded_messages  # noqa: E402
from cascade_reference import chain_modules  # noqa: E402
import hosts  # noqa: E402

TASK = 'point_mass:reach+obstacle+door+speed_limit+force'
KINDS = ['obstacle', 'door', 'speed_limit', 'force']
STAGES = ['base', 'obstacle_0', 'door_0', 'speed_limit_0', 'force_0']
LAYOUTS = {
    'one_host': {'host': ['sim_node', 'recorder', *STAGES]},
    'two_hosts': {'robot': ['sim_node', 'recorder'], 'modules': STAGES},
    'three_hosts': {'sim': ['sim_node'], 'front': STAGES[:2], 'back': [*STAGES[2:], 'recorder']},
}
"""Node names (can_bringup.graph.cascade's) on each host, as in tests/test_hosts.py."""
WARMUP_S = 2.0
"""Steps of the first seconds after the first one are not counted (the chain warms up)."""


def fallbacks(workdir: pathlib.Path, layout: str, mode: str, duration: float, rate: float):
    """Run one layout; return (counted steps, fallbacks among them, fallback reasons)."""
    paths, instances = chain_modules(workdir, 'point_mass', KINDS)
    description = cascade(TASK, dict(zip(instances, map(str, paths))), '/split', sim={
        'mode': 'realtime', 'rate_hz': rate, 'episode_steps': 1000000, 'start_delay': 1.0})
    with hosts.Hosts(list(LAYOUTS[layout])) as net:
        graph = hosts.SplitGraph(net, LAYOUTS[layout], mode, description, workdir)
        try:
            graph.start_cascade()
            sim = graph.start_sim()
            bag_file = graph.bag / 'bag_0.mcap'
            deadline = time.monotonic() + 120
            while not (bag_file.exists() and bag_file.stat().st_size > 4096):
                if time.monotonic() > deadline or sim.poll() is not None:
                    raise RuntimeError(f'{layout}/{mode}: sim did not start stepping: '
                                       f'{pathlib.Path(sim.log_path).read_text()[-1500:]}')
                time.sleep(0.2)
            time.sleep(WARMUP_S + duration + 1.0)
        finally:
            graph.stop()
    rewards = sorted((msg for _, type_name, _, msg in decoded_messages([graph.bag])
                      if type_name == 'can_msgs/msg/StepReward'),
                     key=lambda r: (r.episode, r.step))
    skip = int(WARMUP_S * rate)
    window = rewards[skip:skip + int(duration * rate)]
    reasons = {}
    for r in window:
        if r.fallback:  # 'timeout', or 'rejected: action for ... step k' (arrived late)
            reason = r.fallback_reason.split(':')[0]
            reasons[reason] = reasons.get(reason, 0) + 1
    return len(window), sum(r.fallback for r in window), reasons


def main() -> int:
    """Run every layout with both discovery modes; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--duration', type=float, default=60.0, help='counted s per run')
    parser.add_argument('--rate', type=float, default=50.0, help='control rate, Hz')
    parser.add_argument('--layouts', nargs='+', default=list(LAYOUTS), choices=list(LAYOUTS))
    parser.add_argument('--modes', nargs='+', default=list(hosts.DISCOVERY),
                        choices=list(hosts.DISCOVERY))
    args = parser.parse_args()
    why = hosts.unavailable()
    if why:
        print(f'bench_hosts: {why}', file=sys.stderr)
        return 2
    uptime = subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()
    print(f'machine: {os.cpu_count()} cores; {uptime}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for layout in args.layouts:
            for mode in args.modes:
                work = pathlib.Path(tmp) / f'{layout}_{mode}'
                work.mkdir()
                steps, count, reasons = fallbacks(work, layout, mode, args.duration, args.rate)
                placement = ' | '.join(' + '.join(items) for items in LAYOUTS[layout].values())
                print(f'{layout} ({placement}), discovery {mode}: {count} fallbacks in {steps} '
                      f'steps at {args.rate:g} Hz ({args.duration:g} s)'
                      + (f' {reasons}' if reasons else ''), flush=True)
    uptime = subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()
    print(f'machine after: {uptime}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
