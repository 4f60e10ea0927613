"""
What a CAN module is, independent of its weights: the record both torch and numpy build on.

A module's network reads an input vector x and outputs a Gaussian over y:

- base module (role 'base', kind 'reach'): x = s_0, y = a_0;
- attribute module (role 'attribute', kind e.g. 'obstacle'): x = concat(s_i, a_{i-1}),
  y = a^c_i, and the cascade forms a_i = a_{i-1} + w_i a^c_i. When the spec carries the
  robot's actuator limits (``action_low``/``action_high``, every module trained since 0.2),
  a_{i-1} is first clipped to them: the module reads, and adds its compensation to, the action
  the robot would apply (a base that asks for more than the actuator gives would otherwise
  swallow any compensation smaller than the excess);
- monolithic policy (role 'monolithic', kind 'task', instance 'task'): a policy trained from
  scratch on a whole task (the paper's PPO baselines): x = every instance's S_i concatenated in
  task order (``state_fields`` are ``INSTANCE/FIELD`` names), y = the action. It runs alone,
  never in a cascade with other modules.

The network is three linear layers (two tanh hidden layers) on the normalized input
``clip((x - mean) / sqrt(var + NORM_EPS), -obs_clip, obs_clip)``; the Gaussian has mean
``action_scale * net(x)`` and the state-independent std ``action_scale * exp(log_std)``.
"""

import dataclasses
import math
from typing import Any, Mapping

ROLE_BASE = 'base'
ROLE_ATTRIBUTE = 'attribute'
ROLE_MONOLITHIC = 'monolithic'
BASE_KIND = 'reach'
"""The base attribute's kind and instance name (docs/core_api.md)."""
MONOLITHIC_KIND = 'task'
"""Kind and instance name of a monolithic (from-scratch) policy: it serves the whole task."""

NORM_EPS = 1e-8
"""Added to the running variance before the square root in observation normalization."""
LOG_2PI = math.log(2.0 * math.pi)

GATE_COLUMNS = {
    'obstacle': ('obstacle_clearance',),
    'door': ('door_clearance', 'door_open', 'door_time_to_change', 'door_dx', 'door_low_dy',
             'door_high_dy'),
    'speed_limit': ('limit', 'v_max'),
}
"""The S_i columns the compensation gate of each gated kind reads (can_policy.model.gate)."""


LOOKAHEAD_COLUMNS = ('obstacle_dx', 'obstacle_dy', 'obstacle_vx', 'obstacle_vy', 'root_x_vel',
                     'root_y_vel')
"""What an obstacle gate with a horizon also reads (the point mass's S_i has them)."""

DOOR_LOOKAHEAD_COLUMNS = ('root_x_vel', 'root_y_vel')
"""What a door gate with a horizon also reads (the point mass's S_i has them)."""


def missing_gate_columns(kind: str, fields, lookahead: bool = False) -> tuple[str, ...]:
    """Return the columns a gate of ``kind`` (lookahead: with a horizon) needs, not in fields."""
    extra = {'obstacle': LOOKAHEAD_COLUMNS, 'door': DOOR_LOOKAHEAD_COLUMNS}.get(kind, ())
    need = GATE_COLUMNS.get(kind, ()) + (extra if lookahead else ())
    return tuple(c for c in need if c not in fields)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def instance_kind(instance: str) -> str:
    """Return the attribute kind of an instance name: 'obstacle_1' -> 'obstacle'."""
    if instance in (BASE_KIND, MONOLITHIC_KIND):
        return instance
    kind, sep, index = instance.rpartition('_')
    if not sep or not kind or not index.isdigit():
        raise ValueError(f'not an attribute instance name: {instance!r} (want KIND_K)')
    return kind


@dataclasses.dataclass(frozen=True)
class ModuleSpec:
    """Identity and shape of one CAN module; stored in its checkpoint's JSON."""

    name: str
    """Module name (Action.msg ``module``), e.g. 'point_mass_obstacle'."""
    role: str
    """'base', 'attribute' or 'monolithic'."""
    robot: str
    """Robot the module was trained on: 'point_mass' or 'articulated'."""
    kind: str
    """Attribute kind it serves: 'reach' for the base, else e.g. 'obstacle'."""
    state_fields: tuple[str, ...]
    """Names of the columns of S_i it reads, in order (``env.state_fields(instance)``)."""
    action_dim: int
    """Size of the robot's action vector."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the MLP."""
    action_scale: float = 1.0
    """Output scale of the Gaussian's mean and std."""
    obs_clip: float = 10.0
    """Clip of the normalized input."""
    action_low: tuple[float, ...] = ()
    """Lower actuator limits of the robot; with ``action_high``, an attribute module clips its
    upstream action to them (empty: no clip, as the modules trained before 0.2)."""
    action_high: tuple[float, ...] = ()
    """Upper actuator limits of the robot (see ``action_low``)."""
    gate: tuple[float, ...] = ()
    """The compensation gate g_i(s_i) (:mod:`can_policy.model.gate`): (off, on); an obstacle gate
    may add a horizon (s) it looks ahead, a door gate has (off, on, wall_off, wall_on). The
    cascade adds w_i g_i a^c_i; empty: g_i = 1 (modules trained before 0.3, force modules)."""

    def __post_init__(self):
        """Validate role/kind consistency and the limits."""
        roles = (ROLE_BASE, ROLE_ATTRIBUTE, ROLE_MONOLITHIC)
        if self.role not in roles:
            raise ValueError(f'role must be one of {roles}: {self.role!r}')
        special = {ROLE_BASE: BASE_KIND, ROLE_MONOLITHIC: MONOLITHIC_KIND}
        for role, kind in special.items():
            if (self.role == role) != (self.kind == kind):
                raise ValueError(f'a {self.role} module cannot serve kind {self.kind!r}')
        if self.action_dim <= 0 or not self.state_fields:
            raise ValueError('action_dim and state_fields must be non-empty')
        if len(self.action_low) != len(self.action_high) or (
                self.action_low and len(self.action_low) != self.action_dim):
            raise ValueError(f'action_low and action_high need {self.action_dim} values each '
                             f'or none, got {len(self.action_low)} and {len(self.action_high)}')
        if any(lo > hi for lo, hi in zip(self.action_low, self.action_high)):
            raise ValueError(f'action_low {self.action_low} exceeds action_high '
                             f'{self.action_high}')
        sizes = {'obstacle': (2, 3), 'door': (2, 4, 7, 8), 'speed_limit': (2,)}
        if self.gate and (not self.is_attribute
                          or len(self.gate) not in sizes.get(self.kind, (2,))
                          or self.gate[0] == self.gate[1]
                          or (self.kind == 'door' and len(self.gate) > 2
                              and self.gate[2] == self.gate[3])
                          or (self.kind == 'obstacle' and len(self.gate) == 3
                              and not self.gate[2] > 0.0)
                          or (self.kind == 'door' and len(self.gate) == 8
                              and not self.gate[7] > 0.0)):
            raise ValueError(f'gate must be (off, on) with off != on on an attribute module '
                             '((off, on, horizon > 0) may be given to an obstacle module, '
                             '(off, on, wall_off, wall_on[, plane_off, plane_on, margin'
                             f'[, horizon > 0]]) to a door module), got {self.gate}')
        if self.gate:
            if self.kind not in GATE_COLUMNS:
                raise ValueError(f'a {self.kind} module has no gate, got gate {self.gate}')
            missing = missing_gate_columns(self.kind, self.state_fields,
                                           (self.kind == 'obstacle' and len(self.gate) == 3)
                                           or (self.kind == 'door' and len(self.gate) == 8))
            if missing:
                raise ValueError(f'the {self.kind} gate reads S_i columns {missing}, which the '
                                 'module does not have')
        for name in ('action_scale', 'obs_clip'):
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        for name in ('action_low', 'action_high', 'gate'):
            if not all(_is_number(v) and math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f'{name} must be finite numbers, got {getattr(self, name)}')
        if not all(isinstance(h, int) and h > 0 for h in self.hidden_sizes):
            raise ValueError(f'hidden_sizes must be positive integers, got {self.hidden_sizes}')
        if self.role == ROLE_MONOLITHIC and not all('/' in f for f in self.state_fields):
            raise ValueError('a monolithic policy reads INSTANCE/FIELD state fields')

    @property
    def clips_upstream(self) -> bool:
        """Whether this attribute module clips a_{i-1} to the actuator limits."""
        return self.is_attribute and bool(self.action_low)

    @property
    def source_instances(self) -> tuple[str, ...]:
        """Instances whose S_i the network reads (every one, in task order, if monolithic)."""
        if self.role != ROLE_MONOLITHIC:
            return ()
        seen = []
        for field in self.state_fields:
            instance = field.split('/', 1)[0]
            if instance not in seen:
                seen.append(instance)
        return tuple(seen)

    @property
    def is_attribute(self) -> bool:
        """Whether this is an attribute (compensation) module."""
        return self.role == ROLE_ATTRIBUTE

    @property
    def input_dim(self) -> int:
        """Size of the network input: |S_i|, plus the upstream action for attribute modules."""
        return len(self.state_fields) + (self.action_dim if self.is_attribute else 0)

    def tensor_shapes(self) -> dict[str, tuple[int, ...]]:
        """Return the name and shape of every tensor of the module's state dict."""
        shapes: dict[str, tuple[int, ...]] = {}
        sizes = (self.input_dim,) + tuple(self.hidden_sizes) + (self.action_dim,)
        for layer, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            # nn.Sequential numbering: Linear at even indices, Tanh between.
            shapes[f'net.{2 * layer}.weight'] = (fan_out, fan_in)
            shapes[f'net.{2 * layer}.bias'] = (fan_out,)
        shapes['log_std'] = (self.action_dim,)
        shapes['normalizer.mean'] = (self.input_dim,)
        shapes['normalizer.var'] = (self.input_dim,)
        shapes['normalizer.count'] = ()
        if self.is_attribute:
            shapes['weight'] = ()
        return shapes

    def to_json(self) -> dict[str, Any]:
        """Return the spec as JSON-ready values."""
        data = dataclasses.asdict(self)
        data['state_fields'] = list(self.state_fields)
        data['hidden_sizes'] = list(self.hidden_sizes)
        data['action_low'] = list(self.action_low)
        data['action_high'] = list(self.action_high)
        if self.gate:
            data['gate'] = list(self.gate)
        else:
            del data['gate']  # the JSON of an ungated module is what 0.2 wrote
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> 'ModuleSpec':
        """Build a spec from :meth:`to_json` output (extra keys are ignored)."""
        names = {field.name for field in dataclasses.fields(cls)}
        kwargs = {key: value for key, value in data.items() if key in names}
        kwargs['state_fields'] = tuple(kwargs['state_fields'])
        kwargs['hidden_sizes'] = tuple(kwargs.get('hidden_sizes', (64, 64)))
        for name in ('action_low', 'action_high', 'gate'):
            kwargs[name] = tuple(float(v) for v in kwargs.get(name, ()))
        return cls(**kwargs)
