"""
The one description of the CAN graph: which nodes, their executables, parameters and remaps.

A cascade for a task ``ROBOT:reach[+KIND]*`` is one attribute_node per instance of the task,
in task order (node ``base`` for reach, else the instance's name), each publishing
``<ns>/<node>/action`` and reading its upstream's; sim_node
takes the last stage's output as its ``action``, and starts once every module (and the
recorder) subscribes to its state. :func:`cascade` builds that :class:`Graph`; the demo, the PPO
loop, the one-process runner (:mod:`can_bringup.composed`) and the swap tests start their
nodes from it, and a test checks compose.yaml against it (nav2_bringup keeps node names,
parameters and remaps in one place in the same way).

This module is plain data: it imports no rclpy.
"""

import dataclasses
from typing import Any, Mapping, Optional

from can_sim.task import BASE, TaskSpec

NAMESPACE = '/can'
"""The namespace of compose.yaml's graph."""


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: what ``ros2 run`` starts and how it is wired."""

    name: str
    """Node name (the ``__node`` remap)."""
    package: str
    executable: str
    parameters: tuple[tuple[str, Any], ...] = ()
    """(name, value) of each ``-p`` argument, in order."""
    remaps: tuple[tuple[str, str], ...] = ()
    """(from, to) of each topic remap."""

    def with_parameters(self, **values: Any) -> 'NodeSpec':
        """Return this node with ``values`` set (replacing parameters of the same name)."""
        kept = tuple((k, v) for k, v in self.parameters if k not in values)
        return dataclasses.replace(self, parameters=kept + tuple(values.items()))

    def with_remaps(self, **targets: str) -> 'NodeSpec':
        """Return this node with the remaps of ``targets`` (from=to) replaced or added."""
        kept = tuple((k, v) for k, v in self.remaps if k not in targets)
        return dataclasses.replace(self, remaps=kept + tuple(targets.items()))

    def renamed(self, name: str) -> 'NodeSpec':
        """Return this node under another node name (a second module for one instance)."""
        return dataclasses.replace(self, name=name)

    def parameter(self, name: str, default: Any = None) -> Any:
        """Return the value given to parameter ``name``, or ``default``."""
        return dict(self.parameters).get(name, default)

    def ros_args(self, namespace: str) -> list[str]:
        """Return the arguments after ``--ros-args`` that start this node in ``namespace``."""
        args = ['-r', f'__ns:={namespace}', '-r', f'__node:={self.name}']
        for key, value in self.parameters:
            args += ['-p', f'{key}:={parameter_text(value)}']
        for source, target in self.remaps:
            args += ['-r', f'{source}:={target}']
        return args


def parameter_text(value: Any) -> str:
    """Return ``value`` as rcl reads a ``-p`` value (YAML): true, 1.5, [a, b], text."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(parameter_text(v) for v in value) + ']'
    return str(value)


@dataclasses.dataclass(frozen=True)
class Graph:
    """A cascade graph: its task, namespace and nodes (modules in task order, then the rest)."""

    task: str
    namespace: str
    nodes: tuple[NodeSpec, ...]

    def __getitem__(self, name: str) -> NodeSpec:
        """Return the node named ``name``."""
        for node in self.nodes:
            if node.name == name:
                return node
        raise KeyError(f'no node {name!r} in the graph ({[n.name for n in self.nodes]})')

    @property
    def instances(self) -> tuple[str, ...]:
        """Return the task's instances, in cascade order."""
        return TaskSpec.parse(self.task).instances

    @property
    def modules(self) -> tuple[NodeSpec, ...]:
        """Return the attribute_node of each instance, in cascade order."""
        return tuple(self[module_node_name(inst)] for inst in self.instances)

    def action_topic(self, instance: str) -> str:
        """Return the topic the module serving ``instance`` publishes its a_i on."""
        return action_topic(self.namespace, instance)

    def replace(self, node: NodeSpec, name: Optional[str] = None) -> 'Graph':
        """Return the graph with the node named ``name`` (default: ``node.name``) replaced."""
        name = name or node.name
        self[name]
        return dataclasses.replace(
            self, nodes=tuple(node if n.name == name else n for n in self.nodes))


def module_node_name(instance: str) -> str:
    """Return the node name of the module serving ``instance``: 'base' or the instance."""
    return 'base' if instance == BASE else instance


def action_topic(namespace: str, instance: str) -> str:
    """Return the action topic of the module of ``instance``: ``<namespace>/<node>/action``."""
    return f'{namespace}/{module_node_name(instance)}/action'


def cascade(task: str, modules: Mapping[str, str], namespace: str = NAMESPACE, *,
            recorder: bool = True, sim: Mapping[str, Any] = {},
            module_parameters: Mapping[str, Mapping[str, Any]] = {},
            recorder_parameters: Mapping[str, Any] = {}) -> Graph:
    """
    Return the graph of ``task``: a module per instance, sim_node and (optionally) a recorder.

    ``modules`` maps each instance to a shipped module name or a checkpoint path;
    ``module_parameters`` adds parameters per instance (explore, seed), ``sim`` sim_node's
    (mode, seed, max_episodes, ...) and ``recorder_parameters`` the recorder's.
    """
    chain = TaskSpec.parse(task).instances
    missing = [inst for inst in chain if inst not in modules]
    if missing:
        raise ValueError(f'no module for {missing} of {task}')
    nodes = []
    for k, inst in enumerate(chain):
        remaps = ((('action_in', action_topic(namespace, chain[k - 1])),) if k else ()) + (
            ('action_out', action_topic(namespace, inst)),)
        parameters = (('module', str(modules[inst])), ('instance', inst),
                      *module_parameters.get(inst, {}).items())
        nodes.append(NodeSpec(module_node_name(inst), 'can_policy', 'attribute_node',
                              parameters, remaps))
    if recorder:
        nodes.append(NodeSpec('recorder', 'can_bag', 'recorder',
                              tuple(recorder_parameters.items())))
    # sim_node starts the first episode once every module and the recorder subscribe to its
    # state: no step of a lockstep run is lost.
    sim_parameters = {'task': task, 'min_subscribers': len(chain) + int(recorder), **sim}
    nodes.append(NodeSpec('sim_node', 'can_sim', 'sim_node', tuple(sim_parameters.items()),
                          (('action', action_topic(namespace, chain[-1])),)))
    return Graph(task, namespace, tuple(nodes))
