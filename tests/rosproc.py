"""Start installed executables as `ros2 run` resolves them; wait on them with deadlines."""

import os
import signal
import subprocess
import time

from ament_index_python.packages import get_package_prefix


def executable(package: str, name: str) -> str:
    """Return <prefix>/lib/<package>/<name>, the path ros2run resolves, asserting it exists."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    assert os.access(path, os.X_OK), f'{path} is not an executable'
    return path


def start(package: str, name: str, *ros_args: str, log: str | None = None,
          **kwargs) -> subprocess.Popen:
    """
    Start ``ros2 run package name --ros-args ros_args...`` as a child process.

    Output goes to pipes (read them with :func:`finish`), or, with ``log``, to that file: a
    long-running node must not block on a full pipe that nobody reads.
    """
    cmd = [executable(package, name)]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    if log is not None:
        stream = open(log, 'w')
        proc = subprocess.Popen(cmd, stdout=stream, stderr=subprocess.STDOUT, text=True,
                                **kwargs)
        stream.close()
        proc.log_path = log
        return proc
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
    """
    Wait for ``proc`` up to ``timeout`` s (then kill it); return (code, stdout, stderr).

    For a process started with ``log``, stdout is '' and stderr is the log file's text.
    """
    try:
        out, err = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        code = -9
    if getattr(proc, 'log_path', None):
        with open(proc.log_path) as stream:
            out, err = '', stream.read()
    return code, out, err


def interrupt(proc: subprocess.Popen, timeout: float = 20) -> tuple[int, str, str]:
    """Send SIGINT (Ctrl-C) to ``proc`` if it still runs, then :func:`finish` it."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return finish(proc, timeout=timeout)


def wait_until(condition, timeout: float, interval: float = 0.05) -> bool:
    """Poll ``condition()`` until it is true or ``timeout`` s pass; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return bool(condition())
