"""
Point the ROS 2 wheels' exported CMake targets at this virtual environment.

The ros-jazzy-* wheels were built under /opt/python/cp311-cp311 and their exported CMake
targets (share/*/cmake/*Export.cmake) list include directories under that prefix: the Python
headers and numpy's headers. CMake checks that every INTERFACE_INCLUDE_DIRECTORIES entry
exists, so any interface package that depends on builtin_interfaces or service_msgs (every
package with a .srv does) fails at generate time. This rewrites those paths to the headers of
the interpreter that runs this script. It is idempotent: a second run finds nothing to change.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILD_PREFIX = '/opt/python/cp311-cp311'


def replacements() -> list[tuple[str, str]]:
    """Return (old, new) path pairs, most specific first."""
    py_include = sysconfig.get_paths()['include']
    return [
        (f'{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include', numpy.get_include()),
        (f'{BUILD_PREFIX}/include/python3.11', py_include),
    ]


def main() -> int:
    """Rewrite every CMake file under <prefix>/share that names the wheels' build prefix."""
    prefix = pathlib.Path(sys.prefix)
    changed = 0
    for path in sorted((prefix / 'share').glob('*/cmake/*.cmake')):
        text = path.read_text()
        if BUILD_PREFIX not in text:
            continue
        new = text
        for old, repl in replacements():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f'fix_ros_wheel_prefix: {changed} CMake file(s) pointed at {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
