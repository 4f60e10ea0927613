"""ppo_loop's faults: a bad checkpoint, a child that dies, Ctrl-C and SIGTERM (issue 14, 9)."""

import os
import pathlib
import signal
import subprocess
import time

from modules_fixture import random_module
import pytest
import rosproc

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _loop(tmp_path, init, *extra):
    return subprocess.Popen(
        [rosproc.executable('can_bringup', 'ppo_loop'), '--task', 'point_mass:reach', '--init',
         str(init), '--workdir', str(tmp_path / 'loop'), '--iterations', '2', '--episodes', '50',
         *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _children(pid):
    """Return the PIDs of the processes whose parent is ``pid``."""
    found = []
    for entry in pathlib.Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid):
    try:
        state = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def test_a_bad_checkpoint_is_one_line_at_once(tmp_path):
    (tmp_path / 'junk.json').write_text('{"format": "can_policy.module/1"}')
    (tmp_path / 'junk.safetensors').write_bytes(b'not safetensors')
    start = time.monotonic()
    proc = _loop(tmp_path, tmp_path / 'junk')
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and time.monotonic() - start < 30, err
    assert err.strip().startswith('ppo_loop: --init:') and 'not a valid safetensors' in err
    assert 'Traceback' not in err and len(err.strip().splitlines()) == 1, err


def _wait_for(tmp_path, proc, log, timeout=90):
    deadline = time.monotonic() + timeout
    while not (tmp_path / 'loop' / 'logs' / log).is_file():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    time.sleep(1.0)  # the child is up


def _kill_with_children(proc) -> None:
    """Kill a loop that did not end, and the nodes it runs: else they outlive the test."""
    if proc.poll() is None:
        leftovers = _children(proc.pid)
        proc.kill()
        proc.wait()
        for pid in leftovers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_child_that_dies_ends_the_loop_with_its_error(tmp_path):
    proc = _loop(tmp_path, random_module(tmp_path, 'point_mass', 'reach', 1))
    try:
        _wait_for(tmp_path, proc, 'sim_node.log')
        children = _children(proc.pid)
        sim = [pid for pid in children
               if 'sim_node' in pathlib.Path(f'/proc/{pid}/cmdline').read_text()]
        assert len(sim) == 1, children
        start = time.monotonic()
        os.kill(sim[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        _kill_with_children(proc)
    assert proc.returncode == 1 and time.monotonic() - start < 30, err
    assert "sim_node 'sim' exited with code -9" in err and 'Traceback' not in err, err
    assert not [pid for pid in children if _alive(pid)]


@pytest.mark.parametrize('sig, code', [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_end_every_child_the_recorder_too(tmp_path, sig, code):
    proc = _loop(tmp_path, random_module(tmp_path, 'point_mass', 'reach', 1))
    try:
        _wait_for(tmp_path, proc, 'recorder_0.log')
        children = _children(proc.pid)
        assert len(children) == 3, children  # the module, sim_node, the recorder
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        _kill_with_children(proc)
    assert proc.returncode == code, err
    assert 'every node it started was stopped' in err and 'Traceback' not in err, err
    assert not [pid for pid in children if _alive(pid)]
