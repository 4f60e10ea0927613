"""run_node's teardown: a node whose teardown hangs still ends its process, with its code."""

import subprocess
import sys
import time

SCRIPT = r"""
import ctypes, sys, time
from rclpy.node import Node
from can_ros import node_main

class Node_(Node):
    def __init__(self):
        super().__init__('teardown_probe')
    def summary(self):
        return 'steps=0'
    def destroy_node(self):
        if sys.argv[1] == 'hang':
            time.sleep(60)  # as the middleware's teardown held one node in a test run
        elif sys.argv[1] == 'hang_holding_the_lock':
            # As one held another in CI: in C, with the interpreter lock held (PyDLL keeps it).
            ctypes.PyDLL(None).sleep(60)
        super().destroy_node()

def spin(node):
    raise KeyboardInterrupt  # Ctrl-C while spinning

node_main.TEARDOWN_S = 1.0
sys.exit(node_main.run_node(Node_, 'probe_node', spin, ['probe_node']))
"""


def _run(mode):
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', SCRIPT, mode], capture_output=True,
                          text=True, timeout=60)
    return proc, time.monotonic() - start


def test_a_hanging_teardown_ends_the_process_with_its_code():
    proc, elapsed = _run('hang')
    assert proc.returncode == 0, proc.stderr
    assert elapsed < 30.0, elapsed  # not the 60 s the teardown would hold it
    lines = proc.stderr.strip().splitlines()
    assert 'probe_node: steps=0' in lines, proc.stderr
    assert lines[-1] == ('probe_node: shutting down took over 1 s (held in the middleware); '
                         'exiting with 0'), proc.stderr


def test_a_teardown_that_holds_the_interpreter_lock_ends_too():
    proc, elapsed = _run('hang_holding_the_lock')
    assert proc.returncode == 0, proc.stderr
    assert elapsed < 30.0, elapsed
    assert 'probe_node: steps=0' in proc.stderr.splitlines(), proc.stderr


def test_a_native_exit_timer_ends_the_process_with_its_code_or_is_disarmed():
    script = ('import ctypes, sys, time; from can_ros import node_main; '
              'disarm = node_main.native_exit_timer(0.3, 7); '
              'sys.argv[1] == "disarm" and disarm(); '
              'ctypes.PyDLL(None).sleep(2); sys.exit(3)')
    for mode, code in (('fire', 7), ('disarm', 3)):
        proc = subprocess.run([sys.executable, '-c', script, mode], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == code, (mode, proc.stderr)


def test_a_normal_teardown_says_nothing_more():
    proc, _ = _run('normal')
    assert proc.returncode == 0, proc.stderr
    assert 'shutting down took' not in proc.stderr
    assert 'probe_node: steps=0' in proc.stderr
