"""
Read a training run's ``progress.csv`` (one row per PPO iteration, written by the trainer).

Tools that compare runs (tools/make_results.py, tools/fair_comparison.py) read a few columns as
float arrays; the trainer itself restores typed rows when it resumes (``trainer._read_history``).
"""

import csv
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

CURVE_COLUMNS = ('env_steps', 'random_level', 'episode_reward', 'wall_time')
"""Columns of a learning curve: x (env steps, wall time s), level and episode reward."""


def read_columns(csv_path: Path, columns: Sequence[str] = CURVE_COLUMNS
                 ) -> Optional[dict[str, np.ndarray]]:
    """
    Return ``columns`` of a progress.csv as float arrays, or None when it is missing or empty.

    An empty cell or 'nan' (an iteration that finished no episode) reads as NaN. A column the
    file lacks raises KeyError naming it.
    """
    if not csv_path.is_file():
        return None
    with open(csv_path, newline='') as stream:
        reader = csv.DictReader(stream)
        missing = [c for c in columns if c not in (reader.fieldnames or ())]
        rows = list(reader)
    if not rows:
        return None
    if missing:
        raise KeyError(f'{csv_path}: no column {", ".join(missing)}')
    return {key: np.array([float(r[key]) if r[key] not in ('', 'nan') else np.nan
                           for r in rows])
            for key in columns}
