"""Task strings ``ROBOT:reach[+KIND]*`` and their parsed form (docs/core_api.md, "Tasks")."""

import dataclasses


ROBOTS = ('point_mass', 'articulated')
"""Robots the simulator knows."""

KINDS = ('obstacle', 'door', 'speed_limit', 'force')
"""Add-on attribute kinds; ``reach`` is the base attribute and always comes first."""

BASE = 'reach'
"""Name of the base attribute, its instance and its reward term."""


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """
    A parsed task: the robot, the add-on kinds in task order, and the instance names.

    Instances are ``<kind>_<k>`` with k counting from 0 per kind in task order; the base
    instance is ``'reach'``. ``str(spec)`` gives back the task string.
    """

    robot: str
    """'point_mass' or 'articulated'."""
    kinds: tuple[str, ...]
    """Add-on attribute kinds in task order (without 'reach')."""
    instances: tuple[str, ...] = ()
    """('reach', '<kind>_<k>', ...): filled from ``kinds`` when left empty."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f'unknown robot {self.robot!r}: expected one of {ROBOTS}')
        for kind in self.kinds:
            if kind not in KINDS:
                raise ValueError(f'unknown attribute kind {kind!r}: expected one of {KINDS}')
        expected = instance_names(self.kinds)
        if not self.instances:
            object.__setattr__(self, 'instances', expected)
        elif tuple(self.instances) != expected:
            raise ValueError(f'instances {self.instances} do not match kinds: {expected}')

    @classmethod
    def parse(cls, text: str) -> 'TaskSpec':
        """Parse ``'point_mass:reach+obstacle+obstacle'``; raise ValueError when malformed."""
        robot, sep, attrs = text.strip().partition(':')
        if not sep:
            raise ValueError(f'task {text!r} lacks ":" (expected ROBOT:reach[+KIND]*)')
        parts = attrs.split('+')
        if parts[0] != BASE:
            raise ValueError(f'task {text!r}: the first attribute must be {BASE!r}')
        return cls(robot=robot, kinds=tuple(parts[1:]))

    def kind_of(self, instance: str) -> str:
        """Kind of an instance name ('reach' for the base)."""
        if instance not in self.instances:
            raise KeyError(f'unknown instance {instance!r}: task has {self.instances}')
        return BASE if instance == BASE else self.kinds[self.instances.index(instance) - 1]

    def __str__(self) -> str:
        return f'{self.robot}:' + '+'.join((BASE,) + tuple(self.kinds))


def instance_names(kinds: tuple[str, ...]) -> tuple[str, ...]:
    """('reach', 'obstacle_0', 'obstacle_1', 'door_0', ...) for ``kinds`` in task order."""
    counts: dict[str, int] = {}
    names = [BASE]
    for kind in kinds:
        k = counts.get(kind, 0)
        counts[kind] = k + 1
        names.append(f'{kind}_{k}')
    return tuple(names)
