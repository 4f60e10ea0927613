"""
Add-on attributes of the CAN tasks, one class per kind, all vectorised over the envs.

Every reward term of control step k is a function of the state reached after the step (the
records of step k + 1):

==============  ===================================  =====================================
attribute       reward term of a step                success / termination
==============  ===================================  =====================================
reach (base)    +1 when |end effector - target| <    terminated with success
                target radius
obstacle        -0.3 while the robot touches it      none (penalty zone, not collidable)
door            -0.01 while the robot touches the    none (the walls and the closed panel
                wall or the closed panel             block the robot physically)
speed_limit     -0.3 * max(v_max - L(t), 0)          none
force           0 (changes the dynamics only)        none
==============  ===================================  =====================================

Touching: for the point mass, the sphere meets the shape; for the articulated robot, any capsule
(base or link) does. The door counts as touched within ``DoorConfig.contact_tolerance`` of a
blocking box, since MuJoCo's soft contacts let a pressing robot rest a hair inside or outside it.
Obstacles move on their own; the door's schedule is evaluated at the start of each control step
and held during it. Each class documents how its initial state is drawn (see
:mod:`can_sim.config` for the random level).
"""

import math
from typing import Sequence

from can_sim import geometry
from can_sim.config import EnvConfig
from can_sim.records import (DoorRecord, ForceDisturbanceRecord, ObstacleRecord,
                             SpeedLimitRecord)
from can_sim.robots import PANEL_PARK_Z, RobotGeometry
import numpy as np


def lerp_level(nominal, low, high, u, level):
    """Return nominal + level * (Uniform(low, high) - nominal), ``u`` uniform in [0, 1)."""
    return nominal + level * (low + u * (high - low) - nominal)


def speed_limit_penalty(v_max, limit, coefficient: float = 0.3):
    """Return the paper's speed limit term, -coefficient * max(v_max - L(t), 0)."""
    return -coefficient * np.maximum(np.asarray(v_max) - np.asarray(limit), 0.0)


class Kinematics:
    """Robot state of every env in robot-state order, as the attributes read it."""

    __slots__ = ('q', 'qd', 'base', 'base_v', 'speeds', 'ee', 'cap_a', 'cap_b')

    def __init__(self, q, qd, base, base_v, speeds, ee, cap_a, cap_b):
        self.q = q
        """(N, J) joint positions."""
        self.qd = qd
        """(N, J) joint velocities."""
        self.base = base
        """(N,) base position (0 for the point mass)."""
        self.base_v = base_v
        """(N,) base velocity (0 for the point mass)."""
        self.speeds = speeds
        """(N, J [+ 1]) every joint velocity including the base slide."""
        self.ee = ee
        """(N, 2) end effector."""
        self.cap_a = cap_a
        """(N, S, 2) capsule start points; ``cap_a is cap_b`` for the point mass."""
        self.cap_b = cap_b
        """(N, S, 2) capsule end points."""


class ResetContext:
    """What an attribute may read when it draws its initial state (envs ``idx`` only)."""

    __slots__ = ('idx', 'level', 'ee', 'target', 'x_extent')

    def __init__(self, idx, level, ee, target, x_extent):
        self.idx = idx
        """(k,) indices of the envs being reset."""
        self.level = level
        """(k,) their random levels."""
        self.ee = ee
        """(k, 2) initial end effector."""
        self.target = target
        """(k, 2) target."""
        self.x_extent = x_extent
        """(k, 2) least and largest x covered by the robot's geoms at the start."""


class Attribute:
    """Common interface: reset draws the initial state, update refreshes it at time t."""

    kind = ''
    num_uniforms = 0
    """Uniform draws in [0, 1) per env and reset."""

    def __init__(self, instance: str, ordinal: int, count: int, num_envs: int,
                 robot: RobotGeometry, config: EnvConfig):
        self.instance = instance
        self.ordinal = ordinal
        """k of '<kind>_<k>'."""
        self.count = count
        """How many instances of this kind the task has."""
        self.num_envs = num_envs
        self.robot = robot
        self.config = config

    def reset(self, ctx: ResetContext, u: np.ndarray) -> None:
        """Draw the initial state of envs ``ctx.idx`` from uniforms ``u`` (k, num_uniforms)."""

    def update(self, t: np.ndarray, kin: Kinematics) -> None:
        """Recompute the attribute's state for every env at times ``t`` (N,)."""

    def term(self) -> np.ndarray:
        """Return the (N,) reward term of the current state."""
        return np.zeros(self.num_envs)

    def write_mocap(self, mocap: np.ndarray) -> None:
        """Put this attribute's mocap bodies at their current places in ``mocap`` (N, M, 3)."""

    def record(self, episode: np.ndarray, step: np.ndarray):
        """Return the attribute's record, as copies, at the given episode and step indices."""
        raise NotImplementedError


class Obstacle(Attribute):
    """
    Moving circular obstacle, centre(t) = c0 + A sin(2 pi t / T + phi) n (ObstacleConfig).

    Initial state: c0 beside the point at fraction s of the start-to-target segment, offset
    along its normal by d = offset_nominal * (1 - level) (so that at level 1 the obstacle
    crosses the straight path, and at level 0 it stands still beside it), A, T, phi and the
    radius, all drawn at the random level.
    """

    kind = 'obstacle'
    num_uniforms = 5

    def __init__(self, *args, mocap_id: int = -1, **kwargs):
        super().__init__(*args, **kwargs)
        n = self.num_envs
        self.mocap_id = mocap_id
        self.c0 = np.zeros((n, 2))
        self.normal = np.tile([0.0, 1.0], (n, 1))
        self.amplitude = np.zeros(n)
        self.omega = np.ones(n)
        self.phase = np.zeros(n)
        self.radius = np.full(n, self.config.obstacle.radius_nominal)
        self.center = np.zeros((n, 2))
        self.velocity = np.zeros((n, 2))
        self.in_contact = np.zeros(n, bool)
        self._robot_radius = np.asarray(self.robot.capsule_radii)

    def reset(self, ctx, u):
        cfg = self.config.obstacle
        lv = ctx.level
        s_nom = (self.ordinal + 1.0) / (self.count + 1.0)
        s = lerp_level(s_nom, *cfg.path_fraction_range, u[:, 0], lv)
        amp = lerp_level(cfg.amplitude_nominal, *cfg.amplitude_range, u[:, 1], lv)
        period = lerp_level(cfg.period_nominal, *cfg.period_range, u[:, 2], lv)
        phase_nom = 0.5 * math.pi + self.ordinal * math.pi / self.count
        phase = lerp_level(phase_nom, 0.0, 2.0 * math.pi, u[:, 3], lv)
        radius = lerp_level(cfg.radius_nominal, *cfg.radius_range, u[:, 4], lv)
        path = ctx.target - ctx.ee
        length = np.linalg.norm(path, axis=1)
        unit = np.where(length[:, None] > 1e-9, path / np.maximum(length, 1e-9)[:, None],
                        [1.0, 0.0])
        i = ctx.idx
        normal = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
        side = 1.0 if self.ordinal % 2 == 0 else -1.0
        offset = side * cfg.offset_nominal * (1.0 - lv)
        self.c0[i] = ctx.ee + s[:, None] * path + offset[:, None] * normal
        self.normal[i] = normal
        self.amplitude[i] = amp
        self.omega[i] = 2.0 * math.pi / period
        self.phase[i] = phase
        self.radius[i] = radius

    def update(self, t, kin):
        arg = self.omega * t + self.phase
        self.center = self.c0 + (self.amplitude * np.sin(arg))[:, None] * self.normal
        self.velocity = (self.amplitude * self.omega * np.cos(arg))[:, None] * self.normal
        if kin.cap_a is kin.cap_b:
            d = np.hypot(kin.ee[:, 0] - self.center[:, 0], kin.ee[:, 1] - self.center[:, 1])
            self.in_contact = d < self.radius + self._robot_radius[0]
        else:
            d = geometry.point_segment_distance(self.center[:, None, :], kin.cap_a, kin.cap_b)
            self.in_contact = (d - self._robot_radius < self.radius[:, None]).any(axis=1)

    def term(self):
        return -self.config.obstacle.penalty * self.in_contact

    def write_mocap(self, mocap):
        mocap[:, self.mocap_id, :2] = self.center

    def record(self, episode, step):
        return ObstacleRecord(instance=self.instance, episode=episode.copy(), step=step.copy(),
                              center=self.center.copy(), velocity=self.velocity.copy(),
                              radius=self.radius.copy(), in_contact=self.in_contact.copy())


class Door(Attribute):
    """
    Wall with a doorway whose panel follows a periodic schedule (DoorConfig).

    Initial state: the wall is put between the robot's initial footprint and the target, at a
    fraction of the free gap; the doorway is centred on the straight start-to-target line plus
    an offset; the period and the phase (as a fraction of the period) are drawn at the random
    level (nominal phase 0: the door opens at t = 0). When the target is not beyond the robot's
    footprint the wall is put just past the footprint, toward the target.
    """

    kind = 'door'
    num_uniforms = 4

    def __init__(self, *args, mocap_ids=(-1, -1, -1), **kwargs):
        super().__init__(*args, **kwargs)
        n = self.num_envs
        cfg = self.config.door
        self.mocap_ids = mocap_ids
        self.wall_x = np.zeros(n)
        self.opening_low = np.full(n, -0.5 * cfg.opening_width)
        self.opening_high = np.full(n, 0.5 * cfg.opening_width)
        self.period = np.full(n, cfg.period_nominal)
        self.open_duration = cfg.open_fraction * self.period
        self.phase = np.zeros(n)
        self.open = np.ones(n, bool)
        self.time_to_change = self.open_duration.copy()
        self.in_contact = np.zeros(n, bool)
        self._robot_radius = np.asarray(self.robot.capsule_radii)

    def reset(self, ctx, u):
        cfg = self.config.door
        lv = ctx.level
        x0 = ctx.ee[:, 0]
        tx, ty = ctx.target[:, 0], ctx.target[:, 1]
        forward = tx >= x0
        margin = 0.5 * cfg.thickness + cfg.clearance
        near = np.where(forward, ctx.x_extent[:, 1] + margin, ctx.x_extent[:, 0] - margin)
        far = np.where(forward, tx - 0.5 * cfg.thickness, tx + 0.5 * cfg.thickness)
        gap = np.where(forward, np.maximum(far - near, 0.0), np.minimum(far - near, 0.0))
        frac = lerp_level(0.5, *cfg.gap_fraction_range, u[:, 0], lv)
        wall_x = near + frac * gap
        dx = tx - x0
        slope = np.where(np.abs(dx) > 1e-9, (wall_x - x0) / np.where(dx != 0.0, dx, 1.0), 1.0)
        cross_y = ctx.ee[:, 1] + np.clip(slope, 0.0, 1.0) * (ty - ctx.ee[:, 1])
        center = cross_y + lerp_level(0.0, *cfg.offset_range, u[:, 1], lv)
        center = np.clip(center, *cfg.center_bounds)
        period = lerp_level(cfg.period_nominal, *cfg.period_range, u[:, 2], lv)
        i = ctx.idx
        self.wall_x[i] = wall_x
        self.opening_low[i] = center - 0.5 * cfg.opening_width
        self.opening_high[i] = center + 0.5 * cfg.opening_width
        self.period[i] = period
        self.open_duration[i] = cfg.open_fraction * period
        self.phase[i] = lerp_level(0.0, 0.0, 1.0, u[:, 3], lv) * period

    def update(self, t, kin):
        cfg = self.config.door
        tau = np.mod(t - self.phase, self.period)
        self.open = tau < self.open_duration
        self.time_to_change = np.where(self.open, self.open_duration - tau, self.period - tau)
        d = geometry.door_distance(kin.cap_a, kin.cap_b, self.wall_x, cfg.thickness,
                                   self.opening_low, self.opening_high, self.open)
        self.in_contact = (d - self._robot_radius <= cfg.contact_tolerance).any(axis=1)

    def term(self):
        return -self.config.door.penalty * self.in_contact

    def write_mocap(self, mocap):
        half = geometry.DOOR_HALF_LENGTH
        lower, upper, panel = self.mocap_ids
        mocap[:, lower, 0] = self.wall_x
        mocap[:, lower, 1] = self.opening_low - half
        mocap[:, lower, 2] = 0.0
        mocap[:, upper, 0] = self.wall_x
        mocap[:, upper, 1] = self.opening_high + half
        mocap[:, upper, 2] = 0.0
        self.write_panel(mocap)

    def write_panel(self, mocap):
        """Move the panel into the doorway (closed) or below the floor (open)."""
        panel = self.mocap_ids[2]
        mocap[:, panel, 0] = self.wall_x
        mocap[:, panel, 1] = 0.5 * (self.opening_low + self.opening_high)
        mocap[:, panel, 2] = np.where(self.open, PANEL_PARK_Z, 0.0)

    def record(self, episode, step):
        n = self.num_envs
        return DoorRecord(
            instance=self.instance, episode=episode.copy(), step=step.copy(),
            wall_x=self.wall_x.copy(), thickness=np.full(n, self.config.door.thickness),
            opening_low=self.opening_low.copy(), opening_high=self.opening_high.copy(),
            open=self.open.copy(), time_to_change=self.time_to_change.copy(),
            period=self.period.copy(), open_duration=self.open_duration.copy(),
            phase=self.phase.copy(), in_contact=self.in_contact.copy())


class SpeedLimit(Attribute):
    """
    Speed limit L(t) = mid + amplitude * sin(2 pi t / T + phi) (SpeedLimitConfig).

    v_max is the largest |joint velocity| (the articulated robot's base slide included).
    Initial state: T and phi drawn at the random level (nominal phi = 0).
    """

    kind = 'speed_limit'
    num_uniforms = 2

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        n = self.num_envs
        self.omega = np.full(n, 2.0 * math.pi / self.config.speed_limit.period_nominal)
        self.phase = np.zeros(n)
        self.limit = np.full(n, self.config.speed_limit.mid)
        self.v_max = np.zeros(n)

    def reset(self, ctx, u):
        cfg = self.config.speed_limit
        period = lerp_level(cfg.period_nominal, *cfg.period_range, u[:, 0], ctx.level)
        self.omega[ctx.idx] = 2.0 * math.pi / period
        self.phase[ctx.idx] = lerp_level(0.0, 0.0, 2.0 * math.pi, u[:, 1], ctx.level)

    def update(self, t, kin):
        cfg = self.config.speed_limit
        self.limit = cfg.mid + cfg.amplitude * np.sin(self.omega * t + self.phase)
        self.v_max = np.abs(kin.speeds).max(axis=1)

    def term(self):
        return speed_limit_penalty(self.v_max, self.limit, self.config.speed_limit.coefficient)

    def record(self, episode, step):
        return SpeedLimitRecord(instance=self.instance, episode=episode.copy(), step=step.copy(),
                                limit=self.limit.copy(), v_max=self.v_max.copy())


class ForceDisturbance(Attribute):
    """
    Constant generalized force on one joint, indexed as the action vector (ForceConfig).

    Initial state: the joint is the nominal one with probability 1 - level, else uniform; the
    force is nominal_fraction * force_max[joint] moved toward Uniform(-max, max) by the level.
    """

    kind = 'force'
    num_uniforms = 3

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        n = self.num_envs
        cfg = self.config.force
        if len(cfg.force_max) != self.robot.action_dim:
            raise ValueError(f'ForceConfig.force_max has {len(cfg.force_max)} entries, the '
                             f'{self.robot.name} action has {self.robot.action_dim}')
        self._max = np.asarray(cfg.force_max, dtype=float)
        self.joint_index = np.full(n, cfg.nominal_index, dtype=np.int64)
        self.force = np.full(n, cfg.nominal_fraction * self._max[cfg.nominal_index])

    def reset(self, ctx, u):
        cfg = self.config.force
        dim = self.robot.action_dim
        drawn = np.minimum((u[:, 1] * dim).astype(np.int64), dim - 1)
        index = np.where(u[:, 0] < ctx.level, drawn, cfg.nominal_index)
        fmax = self._max[index]
        self.joint_index[ctx.idx] = index
        self.force[ctx.idx] = lerp_level(cfg.nominal_fraction * fmax, -fmax, fmax, u[:, 2],
                                         ctx.level)

    def add_force(self, idx: np.ndarray, qfrc: np.ndarray, dof_of_action: Sequence[int]) -> None:
        """Add this disturbance to ``qfrc`` (N, nv) for envs ``idx``."""
        dofs = np.asarray(dof_of_action)[self.joint_index[idx]]
        np.add.at(qfrc, (idx, dofs), self.force[idx])

    def record(self, episode, step):
        names = self.robot.action_joints
        return ForceDisturbanceRecord(
            instance=self.instance, episode=episode.copy(), step=step.copy(),
            joint=tuple(names[j] for j in self.joint_index), joint_index=self.joint_index.copy(),
            force=self.force.copy())


ATTRIBUTE_CLASSES = {cls.kind: cls for cls in (Obstacle, Door, SpeedLimit, ForceDisturbance)}
"""Attribute class of each kind."""
