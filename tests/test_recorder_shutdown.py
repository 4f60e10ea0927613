"""A Ctrl-C that shuts the context down inside the recorder's spin is a clean stop, not a crash."""

from can_bag.metadata import info_from_yaml
import can_bag.ros.recorder_node as recorder_node
import pytest
import rclpy

pytestmark = pytest.mark.ros


def test_a_context_shut_down_mid_spin_closes_the_bag_and_exits_0(tmp_path, monkeypatch):
    spins = []

    def spin_once(self, timeout_sec=None):
        # What rclpy's SIGINT handler does under a spin that is building its wait set.
        spins.append(1)
        rclpy.shutdown()
        raise RuntimeError('failed to initialize wait set: the given context is not valid')

    monkeypatch.setattr(recorder_node.SingleThreadedExecutor, 'spin_once', spin_once)
    code = recorder_node.main(['recorder', '--ros-args', '-p', f'output:={tmp_path / "bag"}'])
    assert code == 0 and spins == [1]
    info = info_from_yaml((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert info.custom_data['recorder.lost'] == '0'


def test_an_error_while_running_still_raises(tmp_path, monkeypatch):
    def spin_once(self, timeout_sec=None):
        raise RuntimeError('a bug')

    monkeypatch.setattr(recorder_node.SingleThreadedExecutor, 'spin_once', spin_once)
    with pytest.raises(RuntimeError, match='a bug'):
        recorder_node.main(['recorder', '--ros-args', '-p', f'output:={tmp_path / "bag"}'])


HANGING_TEARDOWN = r"""
import sys, time
import can_bag.ros.recorder_node as recorder_node
from can_ros import node_main
import rclpy

def spin_once(self, timeout_sec=None):
    rclpy.shutdown()  # a Ctrl-C
    raise KeyboardInterrupt

recorder_node.SingleThreadedExecutor.spin_once = spin_once
# As the middleware's teardown held one recorder under load, after its bag was closed.
recorder_node.Recorder.destroy_node = lambda self: time.sleep(60)
node_main.TEARDOWN_S = 1.0
sys.exit(recorder_node.main(['recorder', '--ros-args', '-p', f'output:={sys.argv[1]}']))
"""


def test_a_teardown_that_hangs_after_the_bag_is_closed_exits_with_the_code(tmp_path):
    import subprocess
    import sys
    import time
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', HANGING_TEARDOWN, str(tmp_path / 'bag')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - start < 30.0  # not the 60 s the teardown would hold it
    assert proc.stderr.strip().splitlines()[-1] == (
        'recorder: shutting down took over 1 s (held in the middleware); exiting with 0')
    info = info_from_yaml((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert info.custom_data['recorder.lost'] == '0'
