"""
The import graph of the packages, read from the source: no loops, cores free of rclpy.

Every ``import`` and ``from ... import`` of every module under ``can_*/can_*/`` counts, the ones
inside functions too (a lazy import hides a loop; it does not remove it). A module is a core
module unless it lives in a ``ros`` subpackage or in a package that is all ROS shell
(``can_ros`` but its rclpy-free ``convert`` and ``step_gate``, ``can_bringup``).
"""

import ast
import pathlib
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('can_ros', 'can_sim', 'can_bag', 'can_policy', 'can_bringup')
SHELL_PACKAGES = ('can_ros', 'can_bringup')
CORE_IN_SHELL_PACKAGES = ('can_ros.convert', 'can_ros.step_gate')
"""Modules of a shell package that the cores may import: they must not import rclpy."""
ROS_ONLY = ('rclpy',)


def _modules() -> dict[str, pathlib.Path]:
    """Dotted name -> source file of every module of the packages."""
    out = {}
    for package in PACKAGES:
        base = ROOT / package
        for path in sorted((base / package).rglob('*.py')):
            parts = list(path.relative_to(base).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            out['.'.join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: pathlib.Path) -> set[str]:
    """Top-level names and can_* modules that ``name`` imports, anywhere in its source."""
    found: set[str] = set()
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            # ``from pkg import mod`` imports the module pkg.mod where there is one.
            targets = [f'{base}.{a.name}' if f'{base}.{a.name}' in MODULES else base
                       for a in node.names]
        else:
            continue
        for target in targets:
            while target not in MODULES and '.' in target:
                target = target.rpartition('.')[0]
            found.add(target)
    found.discard(name)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _is_core(name: str) -> bool:
    parts = name.split('.')
    if parts[0] in SHELL_PACKAGES:
        return name in CORE_IN_SHELL_PACKAGES
    return 'ros' not in parts[1:]


def _cycle() -> list[str]:
    """One import loop among the modules, or []."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(name: str) -> list[str]:
        state[name] = 1
        stack.append(name)
        for dep in sorted(GRAPH[name] & MODULES.keys()):
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep)
                if found:
                    return found
        stack.pop()
        state[name] = 2
        return []

    for name in sorted(GRAPH):
        if name not in state:
            found = visit(name)
            if found:
                return found
    return []


def test_the_graph_reads_every_package():
    assert {name.split('.')[0] for name in MODULES} == set(PACKAGES)
    assert 'can_policy.rl.trainer' in GRAPH['can_policy.cli.train']
    assert 'rclpy' in GRAPH['can_sim.ros.sim_node']


def test_no_import_loops():
    assert _cycle() == []


@pytest.mark.parametrize('name', sorted(n for n in MODULES if _is_core(n)))
def test_core_module_imports_no_rclpy(name):
    # Transitively: a core module reaches no module that imports rclpy.
    seen, todo = set(), [name]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        assert not GRAPH[current] & set(ROS_ONLY), f'{name} reaches rclpy through {current}'
        todo.extend(GRAPH[current] & MODULES.keys())
    assert all(_is_core(m) for m in seen), f'{name} imports a ROS shell: {sorted(seen)}'


def _exec_depends(package: str) -> set[str]:
    tree = ElementTree.parse(ROOT / package / 'package.xml')
    return {e.text for e in tree.getroot().iter('exec_depend')}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_dependencies_are_declared_and_acyclic(package):
    uses = {dep.split('.')[0] for name, deps in GRAPH.items() if name.split('.')[0] == package
            for dep in deps if dep.split('.')[0] in PACKAGES + ('can_msgs',)} - {package}
    assert uses <= _exec_depends(package), f'{package} uses {sorted(uses)} undeclared'
    # Packages form a chain: a package uses only packages listed before it.
    order = ('can_msgs',) + PACKAGES
    later = set(order[order.index(package) + 1:])
    assert not uses & later, f'{package} imports {sorted(uses & later)}, which come after it'
