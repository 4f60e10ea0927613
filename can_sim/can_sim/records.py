"""
Typed records of the simulator state, one field per can_msgs message field.

Each record is a frozen dataclass of arrays with a leading env dimension N (N = 1 for one env).
Field names are those of the message (RobotState, ObstacleState, DoorState, SpeedLimitState,
ForceDisturbanceState); ``stamp_ns`` and ``final`` are left out: the wall-clock stamp and the
end-of-episode flag, which the ROS node adds when it publishes. Fields marked ``shared`` hold
one value for every env (robot, joint names, instance).

A ROS node fills a message from ``record.to_single(i)`` and rebuilds a record from a message
with ``Record.from_single(**fields)``; float64 values survive both ways bit for bit, so
:func:`can_sim.observation_from_records` gives the same S_i on either side.
"""

import array
import dataclasses
from typing import Any, Tuple, TypeVar, Union

import numpy as np

_SHARED = {'shared': True}

R = TypeVar('R', bound='_Record')

# A per-env string field is annotated tuple[str, ...]; the older typing spelling still counts.
_STRING_TUPLES = ('tuple[str, ...]', tuple[str, ...], 'Tuple[str, ...]', Tuple[str, ...])


# Shared fields are declared with dataclasses.field(metadata=_SHARED) inline (no helper), so
# that type checkers see them as fields without a default.


class _Record:
    """Conversions between a batched record and the fields of one env's message."""

    def to_single(self, i: int = 0) -> dict[str, Any]:
        """Fields of env ``i`` as plain Python values (lists for vectors), ready for a message."""
        out = {}
        for name, kind, _ in _single_plan(type(self)):
            value = getattr(self, name)
            if kind is _KIND_SHARED:
                out[name] = list(value) if isinstance(value, tuple) else value
            elif isinstance(value, tuple):
                out[name] = value[i]
            else:
                item = value[i]
                out[name] = item.tolist() if isinstance(item, np.ndarray) else item.item()
        return out

    @classmethod
    def from_single(cls: type[R], **fields: Any) -> R:
        """Build an N = 1 record from one message's fields (extra keys, e.g. stamp_ns, ignored)."""
        kwargs: dict[str, Any] = {}
        for name, kind, dtype in _single_plan(cls):
            value = fields[name]
            if kind is _KIND_SHARED:
                kwargs[name] = tuple(value) if isinstance(value, (list, tuple)) else str(value)
            elif kind is _KIND_STRING:
                kwargs[name] = (str(value),)
            elif isinstance(value, (array.array, np.ndarray)):
                # A message's sequence<float64> (array.array) or fixed array (ndarray), copied.
                kwargs[name] = np.array(value, dtype=dtype)[None]
            else:
                kwargs[name] = np.asarray([value], dtype=dtype)
        return cls(**kwargs)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the fields, in order: those of the message the record is built from."""
        return tuple(name for name, _, _ in _single_plan(cls))

    @property
    def num_envs(self) -> int:
        """N, the leading dimension of the per-env fields."""
        return len(getattr(self, 'episode'))


_DTYPES = {
    'episode': np.int64, 'step': np.int64, 'joint_index': np.int64,
    'in_contact': bool, 'open': bool,
}

_KIND_SHARED, _KIND_STRING, _KIND_ARRAY = 'shared', 'string', 'array'
_PLANS: dict[type, tuple[tuple[str, str, Any], ...]] = {}


def _single_plan(cls: type) -> tuple[tuple[str, str, Any], ...]:
    """
    Return (name, kind, dtype) of each field of ``cls``, worked out once per record type.

    ``dataclasses.fields`` and the per-field checks were a third of a message's conversion
    (~37 us for a RobotState; five modules convert each step's in a composed process).
    """
    plan = _PLANS.get(cls)
    if plan is None:
        rows = []
        for f in dataclasses.fields(cls):
            if f.metadata.get('shared'):
                kind = _KIND_SHARED
            elif f.type in _STRING_TUPLES:
                kind = _KIND_STRING
            else:
                kind = _KIND_ARRAY
            rows.append((f.name, kind, _DTYPES.get(f.name, np.float64)))
        plan = _PLANS[cls] = tuple(rows)
    return plan


@dataclasses.dataclass(frozen=True)
class RobotRecord(_Record):
    """can_msgs/RobotState: robot state of each env at one control step (m, rad, s)."""

    robot: str = dataclasses.field(metadata=_SHARED)
    """'point_mass' or 'articulated'."""
    joint_names: tuple[str, ...] = dataclasses.field(metadata=_SHARED)
    """('root_x', 'root_y') or ('joint_1', ..., 'joint_4')."""
    episode: np.ndarray
    """(N,) int64: episode index of each env, from 0."""
    step: np.ndarray
    """(N,) int64: control step within the episode, from 0."""
    sim_time: np.ndarray
    """(N,) simulated time since the episode's reset, s (= step * control period)."""
    joint_positions: np.ndarray
    """(N, J) m or rad."""
    joint_velocities: np.ndarray
    """(N, J) m/s or rad/s."""
    base_position: np.ndarray
    """(N,) articulated: base x on its rail, m; point mass: 0."""
    base_velocity: np.ndarray
    """(N,) articulated: base speed along x, m/s; point mass: 0."""
    end_effector: np.ndarray
    """(N, 2) world (x, y) of the tip or of the mass, m."""
    target: np.ndarray
    """(N, 2) world (x, y) of the target zone's centre, m."""
    target_radius: np.ndarray
    """(N,) radius of the target zone, m."""


@dataclasses.dataclass(frozen=True)
class ObstacleRecord(_Record):
    """can_msgs/ObstacleState of one obstacle instance."""

    instance: str = dataclasses.field(metadata=_SHARED)
    episode: np.ndarray
    step: np.ndarray
    center: np.ndarray
    """(N, 2) m."""
    velocity: np.ndarray
    """(N, 2) m/s."""
    radius: np.ndarray
    """(N,) m."""
    in_contact: np.ndarray
    """(N,) bool: the robot touches the obstacle."""


@dataclasses.dataclass(frozen=True)
class DoorRecord(_Record):
    """can_msgs/DoorState of one door instance (m, s)."""

    instance: str = dataclasses.field(metadata=_SHARED)
    episode: np.ndarray
    step: np.ndarray
    wall_x: np.ndarray
    thickness: np.ndarray
    opening_low: np.ndarray
    opening_high: np.ndarray
    open: np.ndarray  # noqa: A003 - DoorState.open
    """(N,) bool."""
    time_to_change: np.ndarray
    period: np.ndarray
    open_duration: np.ndarray
    phase: np.ndarray
    in_contact: np.ndarray
    """(N,) bool: the robot touches the wall or the closed panel."""


@dataclasses.dataclass(frozen=True)
class SpeedLimitRecord(_Record):
    """can_msgs/SpeedLimitState of one speed limit instance."""

    instance: str = dataclasses.field(metadata=_SHARED)
    episode: np.ndarray
    step: np.ndarray
    limit: np.ndarray
    """(N,) L(t)."""
    v_max: np.ndarray
    """(N,) largest joint speed."""


@dataclasses.dataclass(frozen=True)
class ForceDisturbanceRecord(_Record):
    """can_msgs/ForceDisturbanceState of one force disturbance instance."""

    instance: str = dataclasses.field(metadata=_SHARED)
    episode: np.ndarray
    step: np.ndarray
    joint: tuple[str, ...]
    """Name of the joint the force acts on, per env."""
    joint_index: np.ndarray
    """(N,) int64: index of that joint in the action vector."""
    force: np.ndarray
    """(N,) N or N*m."""


AttributeRecord = Union[ObstacleRecord, DoorRecord, SpeedLimitRecord, ForceDisturbanceRecord]
"""The record of an add-on attribute instance."""
