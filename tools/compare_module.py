"""
Compare a freshly trained module with the shipped one of the same name (tools/train_modules.sh).

    python tools/compare_module.py runs/NAME/module can_policy/models/NAME

Prints, as a diff would, the training summary of both (env steps, final random level and
reward, iterations), whether the weights are bit-identical (sha256 of every tensor), and the
largest absolute weight difference. Exits 0 either way; 2 when a checkpoint cannot be read.
"""

import hashlib
import sys

from can_policy.model.checkpoint import CheckpointError, read_checkpoint
import numpy as np

SUMMARY_KEYS = ('iterations', 'env_steps', 'final_random_level', 'reached_terminal_level',
                'final_episode_reward')


def _load(stem: str):
    """Return (metadata, tensors) of a checkpoint, read as every loader does."""
    checkpoint = read_checkpoint(stem)
    return checkpoint.metadata, checkpoint.tensors


def _digest(tensors) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        h.update(name.encode())
        h.update(np.ascontiguousarray(tensors[name]).tobytes())
    return h.hexdigest()[:16]


def main(argv) -> int:
    """Print the comparison; return the exit code."""
    if len(argv) != 2:
        print('usage: compare_module.py NEW_STEM SHIPPED_STEM', file=sys.stderr)
        return 2
    new_stem, old_stem = argv
    try:
        new_meta, new_t = _load(new_stem)
    except CheckpointError as error:
        print(f'compare_module: cannot read {new_stem}: {error}', file=sys.stderr)
        return 2
    try:
        old_meta, old_t = _load(old_stem)
    except CheckpointError:
        print(f'== {new_stem}: nothing shipped at {old_stem} to compare with')
        return 0
    print(f'--- {old_stem} (shipped)')
    print(f'+++ {new_stem} (this run)')
    for key in SUMMARY_KEYS:
        old = old_meta.get('training', {}).get(key)
        new = new_meta.get('training', {}).get(key)
        if old == new:
            print(f'  {key}: {new}')
        else:
            print(f'- {key}: {old}')
            print(f'+ {key}: {new}')
    same_shapes = old_t.keys() == new_t.keys() and all(
        old_t[k].shape == new_t[k].shape for k in old_t)
    if _digest(old_t) == _digest(new_t):
        print('  weights: bit-identical')
    elif same_shapes:
        diff = max(float(np.max(np.abs(old_t[k].astype(np.float64) - new_t[k])))
                   for k in old_t if old_t[k].size)
        print(f'  weights: differ (largest |difference| {diff:.3g})')
    else:
        print('  weights: differ (other tensor names or shapes)')
    print('  (the shipped files are unchanged; rerun with --ship to replace them)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
