"""
Start and stop node processes the way ``ros2 run`` would, for the supervising commands.

ppo_loop and demo run each node in its own process, resolved as ros2run resolves it
(:func:`can_ros.run.find_executable`), with its output in a log file (a long-running node
must never block on a full pipe), and stop them with SIGINT, as Ctrl-C would. A supervisor
watches its children with :func:`failed_child` (a child that ends by itself is an error, named
with the last line of its log) and ends them all with :func:`stop_all`.
"""

import ctypes
from pathlib import Path
import signal
import subprocess
from typing import Callable, Optional

from can_ros.run import find_executable


def start_node(package: str, executable: str, ros_args: list[str],
               log: Path) -> subprocess.Popen:
    """Start ``ros2 run package executable --ros-args ros_args...`` with output in ``log``."""
    stream = open(log, 'w')
    try:
        proc = subprocess.Popen([find_executable(package, executable), '--ros-args', *ros_args],
                                stdout=stream, stderr=subprocess.STDOUT)
    finally:
        stream.close()
    proc.log_path = Path(log)
    proc.label = executable
    return proc


def last_line(log: Path) -> str:
    """Return the last non-empty line of a log file ('' if none)."""
    try:
        lines = [line for line in Path(log).read_text(errors='replace').splitlines()
                 if line.strip()]
    except OSError:
        return ''
    return lines[-1] if lines else ''


def failed_child(children: dict[str, subprocess.Popen]) -> str:
    """Return one line naming a child that has exited (its code and log's last line), or ''."""
    for name, proc in children.items():
        if proc is not None and proc.poll() is not None:
            log = getattr(proc, 'log_path', None)
            tail = last_line(log) if log else ''
            return (f'{getattr(proc, "label", "child")} {name!r} exited with code '
                    f'{proc.returncode}' + (f': {tail}' if tail else '')
                    + (f' (log: {log})' if log else ''))
    return ''


def stop_node(proc: Optional[subprocess.Popen], timeout: float = 15.0) -> int:
    """Stop ``proc`` with SIGINT (SIGKILL after ``timeout`` s); return its exit code."""
    if proc is None:
        return 0
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def stop_all(children: dict[str, subprocess.Popen], timeout: float = 15.0) -> None:
    """Send SIGINT to every child at once, then wait for each (SIGKILL after ``timeout`` s)."""
    for proc in children.values():
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in children.values():
        stop_node(proc, timeout)


PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal a process gets when its parent dies."""


def parent_death_signal() -> Optional[Callable[[], None]]:
    """
    Return a preexec_fn that makes the child get SIGTERM if its parent dies, or None.

    Even a SIGKILLed parent then leaves no child running. libc is loaded here, in the parent:
    between fork and exec the child only makes the one prctl call.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux
        return None
    return lambda: prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
