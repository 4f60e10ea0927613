"""
The results document (tools/make_results.py) with its evaluations in process, then on Ray.

Both write a trial document under ``runs/bench_results/`` (``--out``): first as usual, every
evaluation in this process one after another, then with ``--ray`` (a local Ray instance, one
evaluation per core, Ray's start included). It prints both wall times, their ratio, the load
before and after, and how many evaluation results came out equal both ways.

    ./can-env python can_bringup/benchmarks/bench_results.py --episodes 100
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / 'runs' / 'bench_results'


def uptime() -> str:
    """Return the load line of ``uptime``."""
    return subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()


def main() -> int:
    """Run both ways; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--episodes', type=int, default=100)
    args = parser.parse_args()
    shutil.rmtree(OUT, ignore_errors=True)
    print(f'{os.cpu_count()} cores; before: {uptime()}', flush=True)
    times = {}
    for way, extra in (('sequential', []), ('ray', ['--ray'])):
        start = time.monotonic()
        proc = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_results.py'),
                               '--episodes', str(args.episodes), '--out', str(OUT / way),
                               *extra], capture_output=True, text=True)
        times[way] = time.monotonic() - start
        if proc.returncode != 0:
            print(f'{way}: make_results failed: {proc.stderr[-2000:]}', file=sys.stderr)
            return 1
        print(f'{way}: {times[way]:.0f} s; {uptime()}', flush=True)
    results = sorted((OUT / 'sequential' / 'eval').glob('*.json'))
    same = sum(json.loads(p.read_text()) == json.loads(
        (OUT / 'ray' / 'eval' / p.name).read_text()) for p in results)
    print(f'wall time ratio, in process / Ray: {times["sequential"] / times["ray"]:.2f}x '
          f'(the whole document: the evaluations, then the rollouts and plots both ways do); '
          f'evaluations equal both ways: {same} of {len(results)}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
