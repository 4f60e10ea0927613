"""The colcon workspace builds from a clean copy of the repo, in the layout ros2 run uses."""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _clean_copy(dest: pathlib.Path) -> None:
    """Copy what a clone would hold: tracked files and untracked ones git does not ignore."""
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=ROOT,
                           check=True, capture_output=True).stdout.decode().split('\0')
    for name in filter(None, files):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name, follow_symlinks=False)


@pytest.mark.slow
def test_workspace_builds_from_a_clean_copy(tmp_path):
    _clean_copy(tmp_path)
    assert not (tmp_path / 'ros_ws' / 'install').exists()
    env = dict(os.environ)
    venv = sys.prefix
    # Only the venv underlays the new workspace: nothing of this checkout's ros_ws leaks in.
    env['AMENT_PREFIX_PATH'] = venv
    env['CMAKE_PREFIX_PATH'] = venv
    env['PYTHONPATH'] = ''
    (tmp_path / 'ros_ws').mkdir(exist_ok=True)
    result = subprocess.run(
        ['colcon', 'build', '--base-paths', '../can_msgs', '../can_ros', '../can_sim',
         '../can_bag', '../can_policy', '../can_bringup',
         '--event-handlers', 'console_cohesion-'],
        cwd=tmp_path / 'ros_ws', env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    install = tmp_path / 'ros_ws' / 'install'
    for package, exe in [('can_ros', 'topic_pub'), ('can_ros', 'topic_echo'),
                         ('can_policy', 'train'), ('can_policy', 'evaluate')]:
        path = install / package / 'lib' / package / exe
        assert os.access(path, os.X_OK), f'missing {path}'
        assert (install / package / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / package).exists()
    probe = ('from ament_index_python.packages import get_package_prefix as p;'
             'from can_msgs.msg import RobotState, Action;'
             'from can_msgs.srv import Reset;'
             'print(p("can_msgs"), p("can_sim"))')
    shell = f"source {install}/local_setup.bash && {sys.executable} -c '{probe}'"
    result = subprocess.run(['bash', '-c', shell], env=env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert str(install / 'can_msgs') in result.stdout and str(install / 'can_sim') in result.stdout
