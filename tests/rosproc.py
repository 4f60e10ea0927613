"""Start installed executables as `ros2 run` resolves them; wait on them with deadlines."""

import os
import subprocess
import time

from ament_index_python.packages import get_package_prefix


def executable(package: str, name: str) -> str:
    """Return <prefix>/lib/<package>/<name>, the path ros2run resolves, asserting it exists."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    assert os.access(path, os.X_OK), f'{path} is not an executable'
    return path


def start(package: str, name: str, *ros_args: str, **kwargs) -> subprocess.Popen:
    """Start ``ros2 run package name --ros-args ros_args...`` as a child process."""
    cmd = [executable(package, name)]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
    """Wait for ``proc`` up to ``timeout`` s (then kill it); return (code, stdout, stderr)."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return -9, out, err
    return proc.returncode, out, err


def wait_until(condition, timeout: float, interval: float = 0.05) -> bool:
    """Poll ``condition()`` until it is true or ``timeout`` s pass; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return bool(condition())
