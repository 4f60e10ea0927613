"""
Make ``import can_<name>`` give the package can_<name>/can_<name> in every package's tests.

With ``--import-mode=importlib`` (pytest.ini) pytest names can_sim/test/test_task.py
``can_sim.test.test_task`` and, to import it, creates a parent module ``can_sim`` from the
folder can_sim/ (a namespace package without the code) unless ``can_sim`` is imported already.
This file is loaded before any package's tests: it imports the real packages first.

It also fails a test module that leaves a DDS participant open in the test process.
"""

import gc
import importlib
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.abspath(__file__))
PACKAGES = ('can_ros', 'can_sim', 'can_bag', 'can_policy', 'can_bringup')

for _name in PACKAGES:
    _package_root = os.path.join(ROOT, _name)
    if _package_root not in sys.path:
        sys.path.insert(0, _package_root)
    importlib.import_module(_name)


def open_udp_sockets() -> int:
    """Count the UDP sockets this process holds (a DDS participant holds four)."""
    inodes = set()
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            with open(table) as rows:
                inodes.update(f'socket:[{row.split()[9]}]' for row in list(rows)[1:])
        except OSError:
            pass
    fds = f'/proc/{os.getpid()}/fd'
    count = 0
    for fd in os.listdir(fds):
        try:
            count += os.readlink(f'{fds}/{fd}') in inodes
        except OSError:  # closed meanwhile (the listing's own descriptor among them)
            pass
    return count


@pytest.fixture(autouse=True, scope='module')
def no_participant_left_open(request):
    """
    Fail the module whose tests leave UDP sockets open in this process: a DDS participant.

    A context stays open until its nodes are destroyed and it is shut down. Every one left
    open pushes later processes' participant ids up, and with ROS_AUTOMATIC_DISCOVERY_RANGE=
    LOCALHOST rmw_fastrtps announces a participant to the first 32 ids only
    (maxInitialPeersRange): a CI run's ``ros2 node list`` never saw a node started after some
    30 leaked participants.
    """
    before = open_udp_sockets()
    yield
    gc.collect()
    left = open_udp_sockets() - before
    if left > 0:
        pytest.fail(f'{request.module.__name__} left {left} UDP sockets open in the test '
                    'process: a DDS participant whose nodes were not destroyed or whose '
                    'context was not shut down', pytrace=False)
