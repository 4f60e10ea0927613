"""
Resolve and start an executable the way `ros2 run PKG EXE` does (ros2run's resolution).

ros2run finds the package's install prefix through the ament index
(ament_index_python.get_package_prefix) and runs ``<prefix>/lib/<package>/<executable>``. This
module does exactly that, for the places where ros2cli is not installed (tools/bin/ros2 and the
compose launcher), so that both resolve the same file that a real Jazzy install would run.
"""

import os
import sys

from ament_index_python.packages import get_package_prefix, PackageNotFoundError


class ExecutableNotFound(LookupError):
    """The package or the executable is not in the ament index."""


def find_executable(package: str, executable: str) -> str:
    """Return the path of ``executable`` of ``package``, as ros2run resolves it."""
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise ExecutableNotFound(f'package {package!r} not found in AMENT_PREFIX_PATH') from None
    path = os.path.join(prefix, 'lib', package, executable)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        libdir = os.path.join(prefix, 'lib', package)
        found = sorted(os.listdir(libdir)) if os.path.isdir(libdir) else []
        raise ExecutableNotFound(
            f'no executable {executable!r} in package {package!r} ({libdir}); found: {found}')
    return path


def main(argv: list[str] | None = None) -> int:
    """Replace this process with ``PKG EXE ARGS...`` (what `ros2 run` does)."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print('usage: ros2 run PACKAGE EXECUTABLE [ARGS...]', file=sys.stderr)
        return 2
    try:
        path = find_executable(argv[0], argv[1])
    except ExecutableNotFound as exc:
        print(f'ros2 run: {exc}', file=sys.stderr)
        return 1
    os.execv(path, [path, *argv[2:]])
    return 0  # not reached


if __name__ == '__main__':
    sys.exit(main())
