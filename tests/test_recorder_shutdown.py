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
