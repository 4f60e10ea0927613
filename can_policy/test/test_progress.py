"""progress.read_columns reads the trainer's progress.csv as the comparison tools need it."""

from can_policy.rl import progress
import numpy as np
import pytest


def test_columns_read_as_floats_with_empty_cells_as_nan(tmp_path):
    path = tmp_path / 'progress.csv'
    path.write_text('iteration,env_steps,random_level,episode_reward,wall_time\n'
                    '0,512,0.05,,1.5\n'
                    '1,1024,0.06,nan,3.0\n'
                    '2,1536,0.072,0.75,4.5\n')
    log = progress.read_columns(path)
    assert sorted(log) == sorted(progress.CURVE_COLUMNS)
    np.testing.assert_array_equal(log['env_steps'], [512, 1024, 1536])
    assert np.isnan(log['episode_reward'][:2]).all() and log['episode_reward'][2] == 0.75
    assert list(progress.read_columns(path, ('iteration',))) == ['iteration']


def test_missing_or_empty_log_is_none_and_a_missing_column_is_named(tmp_path):
    assert progress.read_columns(tmp_path / 'absent.csv') is None
    empty = tmp_path / 'empty.csv'
    empty.write_text('env_steps,random_level\n')
    assert progress.read_columns(empty) is None
    short = tmp_path / 'short.csv'
    short.write_text('env_steps,random_level\n512,0.05\n')
    with pytest.raises(KeyError, match='no column episode_reward'):
        progress.read_columns(short)
