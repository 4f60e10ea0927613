"""
Training jobs one after another against the same jobs as Ray tasks (can_bringup.fanout).

The jobs are the eight attribute modules' trainer commands as ``tools/train_modules.sh --print
attributes`` prints them, each shortened to ``--steps`` env steps (appended
``--total-env-steps``, which the trainer's last flag wins). Both ways run in scratch roots that
link to this repository (so the shipped bases are read, nothing is written into runs/):
first each command in turn, then all of them through fanout on a local Ray instance (one job
per core), Ray's start included in its wall time. It prints both wall times, their ratio, the
machine's load before and after, and whether each module came out bit-identical both ways.

    ./can-env python can_bringup/benchmarks/bench_fanout.py --steps 20000
"""

import argparse
import os
from pathlib import Path
import shlex
import subprocess
import sys
import tempfile
import time

from can_bringup import fanout

ROOT = Path(__file__).resolve().parents[2]


def uptime() -> str:
    """Return the load line of ``uptime``."""
    return subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()


def main() -> int:
    """Run both ways; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--steps', type=int, default=20000, help='env steps per module')
    parser.add_argument('--what', default='attributes', help='train_modules.sh names')
    args = parser.parse_args()
    printed = subprocess.run(['bash', str(ROOT / 'tools' / 'train_modules.sh'), '--print',
                              *args.what.split()], capture_output=True, text=True, check=True)
    commands = [f'{line} --total-env-steps {args.steps}'
                for line in printed.stdout.splitlines() if line.strip()]
    jobs = fanout.read_commands(commands)
    print(f'{len(jobs)} jobs of {args.steps} env steps; {os.cpu_count()} cores; before: '
          f'{uptime()}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        roots = {way: Path(tmp) / way for way in ('sequential', 'ray')}
        for way, root in roots.items():
            root.mkdir()
            fanout.mirror_root(ROOT, root, {'runs'})
        start = time.monotonic()
        for job in jobs:
            subprocess.run([sys.executable, *job.argv[1:]], cwd=roots['sequential'], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        sequential = time.monotonic() - start
        print(f'one after another: {sequential:.0f} s; {uptime()}', flush=True)
        start = time.monotonic()
        outcomes = fanout.run_jobs(jobs, roots['ray'], report=lambda line: None)
        on_ray = time.monotonic() - start
        print(f'Ray (local, {os.cpu_count()} at once, its start included): {on_ray:.0f} s; '
              f'{uptime()}', flush=True)
        failed = [o.job.name for o in outcomes if o.status != 'done']
        same = sum((roots['sequential'] / o.job.outputs[0] / 'module.safetensors').read_bytes()
                   == (roots['ray'] / o.job.outputs[0] / 'module.safetensors').read_bytes()
                   for o in outcomes if o.status == 'done')
    print(f'wall time ratio, one after another / Ray: {sequential / on_ray:.2f}x; modules '
          f'bit-identical both ways: {same} of {len(jobs)}'
          + (f'; failed on Ray: {", ".join(failed)}' if failed else ''), flush=True)
    print(shlex.join(['jobs:', *[j.name for j in jobs]]))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
