"""Bad input on the command line is one line naming the problem and exit code 2 (issue 13)."""

import os
import pathlib
import subprocess

import pytest
import rosproc

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd=None, env=None, timeout: float = 120) -> tuple[int, str]:
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    return result.returncode, result.stderr


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip() and 'RTPS_TRANSPORT' not in line]
    assert len(lines) == 1 and 'Traceback' not in err, err
    return lines[0]


def test_a_task_typo_in_train_and_evaluate():
    code, err = _run([rosproc.executable('can_policy', 'train'), '--task',
                      'point_mass:reach+obstacel', '--module-name', 'x'])
    assert code == 2 and "unknown attribute kind 'obstacel'" in _one_line(err)
    code, err = _run([rosproc.executable('can_policy', 'evaluate'), '--task',
                      'pointmass:reach', '--modules', 'reach=point_mass_base'])
    assert code == 2 and "unknown robot 'pointmass'" in _one_line(err)


def test_a_missing_bag_in_train_from_bags(tmp_path):
    init = str(ROOT / 'can_policy/models/point_mass_base')
    code, err = _run([rosproc.executable('can_policy', 'train_from_bags'), '--task',
                      'point_mass:reach', '--init', init,
                      '--bags', str(tmp_path / 'nope'), '--out', str(tmp_path / 'out')])
    assert code == 2 and 'no such bag' in _one_line(err)


@pytest.mark.ros
def test_node_errors_name_the_problem_once(tmp_path):
    code, err = _run([rosproc.executable('can_sim', 'sim_node'), '--ros-args',
                      '-p', 'task:=point_mass:reach+obstacel'])
    line = _one_line(err)
    assert code == 2 and line.startswith('sim_node: unknown attribute kind'), line
    # A relative parameter file, from a directory where it is not.
    code, err = _run([rosproc.executable('can_sim', 'sim_node'), '--ros-args', '--params-file',
                      'can_sim/config/sim_node.yaml'], cwd=tmp_path)
    line = _one_line(err)
    assert code == 2 and f'no such file (relative to {tmp_path})' in line, line
    # An integer where a float is expected is taken as that float.
    code, err = _run([rosproc.executable('can_ros', 'topic_echo'), '--ros-args', '-p',
                      'type:=std_msgs/msg/String', '-p', 'count:=1', '-p', 'timeout:=1'])
    assert code == 1 and 'timeout: 0 of 1 messages' in _one_line(err)


def test_ros2_outside_the_environment_says_what_to_do():
    env = {'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp')}
    code, err = _run([str(ROOT / 'tools/bin/ros2'), 'topic', 'list'], env=env)
    assert code == 2 and 'source env.sh' in _one_line(err)
    code, err = _run([str(ROOT / 'can-env'), 'no_such_command'], env=env)
    assert code == 2 and 'no_such_command: command not found' in _one_line(err)
