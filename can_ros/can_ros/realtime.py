"""
Realtime scheduling and CPU affinity of a control-path process, asked for by environment.

A process of the control path (sim_node, the attribute modules, the recorder) is woken once
per message. Under the default policy (SCHED_OTHER) a woken node waits behind whatever else
runs on its core, a training run for instance: on the 2-core machine the 5-module chain's p99
was 8 ms quiet and far worse loaded. SCHED_FIFO runs it at once, ahead of every SCHED_OTHER
task (can_bringup/benchmarks/bench_chain.py measures both).

Two variables, read before ``rclpy.init`` so that the middleware's threads (Fast DDS creates
its receive and event threads at init, and a new thread inherits its creator's policy and
affinity) get them too:

- ``CAN_SCHED_FIFO``: the SCHED_FIFO priority, 1 to 99 (unset or 0: leave the policy alone);
- ``CAN_CPUS``: the CPUs the process may run on, e.g. ``1`` or ``0,1`` or ``0-3``.

Where the kernel does not permit it (no CAP_SYS_NICE, a container without it), the process
warns once and runs on under the default policy: a slower loop, not a stopped one. A value
that is not a number or not a CPU list is a :class:`ValueError` (the nodes print it as one line
and exit 2). This module imports no rclpy.
"""

import errno
import os
from typing import Mapping, NamedTuple, Optional

PRIORITY_VARIABLE = 'CAN_SCHED_FIFO'
CPUS_VARIABLE = 'CAN_CPUS'


class Scheduling(NamedTuple):
    """What a process asks for: a SCHED_FIFO priority (0: none) and a CPU set (None: any)."""

    priority: int
    cpus: Optional[frozenset[int]]


def parse_cpus(text: str) -> frozenset[int]:
    """Parse a CPU list as taskset -c writes it (``0,2-3``); raise ValueError."""
    cpus: set[int] = set()
    for part in text.split(','):
        part = part.strip()
        low, sep, high = part.partition('-')
        if not low.isdigit() or (sep and not high.isdigit()):
            raise ValueError(f'{CPUS_VARIABLE}={text!r}: not a CPU list such as 1 or 0,1 or 0-3')
        first, last = int(low), int(high) if sep else int(low)
        if last < first:
            raise ValueError(f'{CPUS_VARIABLE}={text!r}: the range {part} is empty')
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


def from_environment(environ: Mapping[str, str] = os.environ) -> Scheduling:
    """Read :data:`PRIORITY_VARIABLE` and :data:`CPUS_VARIABLE`; raise ValueError."""
    text = environ.get(PRIORITY_VARIABLE, '').strip()
    priority = 0
    if text:
        if not text.isdigit() or not 0 <= int(text) <= 99:
            raise ValueError(f'{PRIORITY_VARIABLE}={text!r}: a SCHED_FIFO priority is 1 to 99 '
                             '(0 or unset: the default policy)')
        priority = int(text)
    cpus_text = environ.get(CPUS_VARIABLE, '').strip()
    return Scheduling(priority, parse_cpus(cpus_text) if cpus_text else None)


def _threads() -> list[int]:
    """Return the ids of this process's threads, the calling one (0) first."""
    try:
        others = [int(tid) for tid in os.listdir('/proc/self/task')]
    except OSError:
        others = []
    return [0] + [tid for tid in others if tid != os.getpid()]


def apply(scheduling: Scheduling) -> list[str]:
    """
    Apply ``scheduling`` to every thread of the process, and so to the threads it starts later.

    The threads already running count too: numpy's OpenBLAS starts its pool at import, long
    before a node can read its environment (tests/test_realtime_loop.py found three of them
    left under SCHED_OTHER). Return the warnings: one line per request the kernel refused (not
    permitted, a CPU that is not there). Nothing is raised for a refusal: the process runs on
    as it was.
    """
    warnings = []
    threads = _threads()
    if scheduling.cpus is not None:
        try:
            for tid in threads:
                os.sched_setaffinity(tid, scheduling.cpus)
        except OSError as exc:
            warnings.append(f'{CPUS_VARIABLE}: CPUs {sorted(scheduling.cpus)} refused '
                            f'({exc.strerror}); running on CPUs {sorted(os.sched_getaffinity(0))}')
    if scheduling.priority:
        try:
            for tid in threads:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(scheduling.priority))
        except OSError as exc:
            why = ('not permitted: needs root or CAP_SYS_NICE' if exc.errno == errno.EPERM
                   else exc.strerror)
            warnings.append(f'{PRIORITY_VARIABLE}={scheduling.priority}: SCHED_FIFO refused '
                            f'({why}); running under the default policy')
    return warnings


def describe(pid: int = 0) -> str:
    """Return ``SCHED_FIFO 50 on CPUs [1]`` (or ``SCHED_OTHER on ...``) for process ``pid``."""
    policy = os.sched_getscheduler(pid)
    names = {os.SCHED_OTHER: 'SCHED_OTHER', os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_RR: 'SCHED_RR',
             os.SCHED_BATCH: 'SCHED_BATCH', os.SCHED_IDLE: 'SCHED_IDLE'}
    name = names.get(policy, str(policy))
    if policy in (os.SCHED_FIFO, os.SCHED_RR):
        name += f' {os.sched_getparam(pid).sched_priority}'
    return f'{name} on CPUs {sorted(os.sched_getaffinity(pid))}'
