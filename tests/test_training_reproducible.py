"""
Training is bit-for-bit reproducible on one machine: two runs, two processes, one weights hash.

Across machines it is not guaranteed: numpy's OpenBLAS and PyTorch choose SIMD kernels by CPU,
which round differently (README, "Training and evaluation"). Thread counts are fixed by the
trainer (``torch_threads``, OpenBLAS limited to the same), and every generator is seeded.
"""

import hashlib
import pathlib
import subprocess

import pytest
import rosproc

STEPS = 16384  # 8 PPO iterations of the point-mass base: past where a cross-machine rerun drifted


def _train(out: pathlib.Path) -> subprocess.Popen:
    return subprocess.Popen(
        [rosproc.executable('can_policy', 'train'), '--task', 'point_mass:reach',
         '--total-env-steps', str(STEPS), '--no-progress', '--no-plot', '--no-tensorboard',
         '--out-dir', str(out), '--run-name', 'r'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_two_runs_write_the_same_weights_and_log(tmp_path):
    runs = [tmp_path / 'a', tmp_path / 'b']
    procs = [_train(run) for run in runs]
    for proc in procs:
        code, out, err = rosproc.finish(proc, 300)
        assert code == 0, out + err
    digests = [hashlib.sha256((run / 'r' / 'module.safetensors').read_bytes()).hexdigest()
               for run in runs]
    assert digests[0] == digests[1]
    logs = [(run / 'r' / 'progress.csv').read_text().splitlines() for run in runs]
    assert len(logs[0]) == STEPS // 2048 + 1
    # Every column but the wall-clock ones (time, steps per second) is identical.
    header = logs[0][0].split(',')
    keep = [i for i, name in enumerate(header) if 'time' not in name and 'per_s' not in name
            and 'sps' not in name]
    rows = [[[line.split(',')[i] for i in keep] for line in log] for log in logs]
    assert rows[0] == rows[1]
