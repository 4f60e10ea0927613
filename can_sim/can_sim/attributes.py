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
:mod:`can_sim.config` for the random level) and which episodes it refuses as infeasible
(:meth:`Attribute.feasible`: the env redraws those, so no task asks for the impossible).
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

    __slots__ = ('idx', 'level', 'ee', 'target', 'x_extent', 'cap_a', 'cap_b', 'speeds')

    def __init__(self, idx, level, ee, target, x_extent, cap_a=None, cap_b=None, speeds=None):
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
        self.cap_a = cap_a
        """(k, S, 2) initial capsule start points (the point mass: its centre, S = 1)."""
        self.cap_b = cap_b
        """(k, S, 2) initial capsule end points."""
        self.speeds = speeds
        """(k, J [+ 1]) initial joint velocities, base slide included."""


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

    def feasible(self, ctx: ResetContext) -> np.ndarray:
        """
        Return (k,) bool: whether envs ``ctx.idx``, just reset, can satisfy this attribute.

        A necessary condition per kind (documented in each class); the env redraws the
        episodes where it fails. The default accepts every episode.
        """
        return np.ones(len(ctx.idx), bool)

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

    Feasible (ObstacleConfig): the obstacle does not touch a robot that stands still during
    the first ``start_window`` s (gap >= ``start_margin``: the robot has time to react), and at
    some time of the episode a point of the target zone is free of it (the end effector can
    enter the zone without touching it).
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

    def centers(self, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Return the centres (k, M, 2) of envs ``idx`` at times ``t`` (M,)."""
        arg = self.omega[idx, None] * t[None, :] + self.phase[idx, None]
        return self.c0[idx, None, :] + (self.amplitude[idx, None] * np.sin(arg))[
            ..., None] * self.normal[idx, None, :]

    def feasible(self, ctx):
        """Return whether the start is clear and the target zone is free at some time."""
        cfg = self.config.obstacle
        dt = self.config.control_dt
        times = np.arange(self.config.episode_steps + 1) * dt
        centers = self.centers(ctx.idx, times)
        radius = self.radius[ctx.idx]
        early = times <= cfg.start_window + 1e-9
        # Start: least gap between the still robot's capsules and the circle over the window.
        c = centers[:, early, None, :]
        gap = geometry.point_segment_distance(c, ctx.cap_a[:, None], ctx.cap_b[:, None])
        gap = (gap - self._robot_radius).min(axis=(1, 2)) - radius
        start_ok = gap >= cfg.start_margin
        # Target: some time at which the zone keeps a point farther than r + r_tip from c(t).
        d = np.hypot(*(centers - ctx.target[:, None, :]).transpose(2, 0, 1))
        need = radius + self._robot_radius[-1] - self.config.target_radius + cfg.target_margin
        target_ok = (d >= need[:, None]).any(axis=1)
        return start_ok & target_ok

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
    an offset; the period and the first opening (a fraction of the closed duration) are drawn
    at the random level: the door is closed at t = 0 and opens in time slots, as in the paper.
    When the target is not beyond the robot's footprint the wall is put just past the footprint,
    toward the target.

    Feasible: some open slot can be used at the speed bound ``DoorConfig.reach_speed``: the end
    effector reaches the doorway before the slot ends and, leaving no earlier than the slot
    starts, the target zone before the episode ends (straight lines at that speed: a necessary
    condition). For the articulated robot the arm, whose base cannot pass the wall, must also
    be long enough to reach the target zone through the doorway.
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
        first = lerp_level(cfg.first_open_nominal, *cfg.first_open_range, u[:, 3], lv)
        self.phase[i] = first * (1.0 - cfg.open_fraction) * period

    def _doorway_points(self, idx: np.ndarray, radius: float, count: int = 9) -> np.ndarray:
        """Return (k, count, 2) points of the doorway a robot of ``radius`` can pass through."""
        low = self.opening_low[idx] + radius
        high = np.maximum(self.opening_high[idx] - radius, low)
        y = low[:, None] + np.linspace(0.0, 1.0, count)[None, :] * (high - low)[:, None]
        x = np.broadcast_to(self.wall_x[idx, None], y.shape)
        return np.stack([x, y], axis=-1)

    def feasible(self, ctx):
        """Return whether an open slot can be used (and, articulated, reached through)."""
        cfg = self.config.door
        idx = ctx.idx
        t_end = self.config.episode_steps * self.config.control_dt
        points = self._doorway_points(idx, float(self._robot_radius.max()))
        d_in = np.hypot(*(points - ctx.ee[:, None, :]).transpose(2, 0, 1))
        d_out = np.maximum(np.hypot(*(ctx.target[:, None, :] - points).transpose(2, 0, 1))
                           - self.config.target_radius, 0.0)
        t_in = d_in / cfg.reach_speed
        t_out = d_out / cfg.reach_speed
        ok = np.zeros(len(idx), bool)
        period = self.period[idx, None]
        for k in range(int(np.ceil(t_end / period.min())) + 1):
            start = self.phase[idx, None] + k * period
            end = start + self.open_duration[idx, None]
            ok |= ((t_in <= end) & (np.maximum(start, t_in) + t_out <= t_end)).any(axis=1)
        if len(self.robot.link_lengths):
            # The chain from a base on the near side through the doorway to the target zone.
            side = np.where(ctx.target[:, 0] >= ctx.ee[:, 0], -1.0, 1.0)
            keep = (self.robot.base_half_length + self._robot_radius[0]
                    + 0.5 * cfg.thickness)
            base = np.stack([self.wall_x[idx] + side * keep, np.zeros(len(idx))], axis=1)
            chain = (np.hypot(*(points - base[:, None, :]).transpose(2, 0, 1))
                     + np.hypot(*(ctx.target[:, None, :] - points).transpose(2, 0, 1)))
            reach = sum(self.robot.link_lengths) + self.config.target_radius
            ok &= (chain <= reach).any(axis=1)
        return ok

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
    Feasible: the robot starts below the limit, v_max(0) <= start_fraction * L(0).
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

    def feasible(self, ctx):
        """Return whether the robot starts below the limit."""
        cfg = self.config.speed_limit
        limit0 = cfg.mid + cfg.amplitude * np.sin(self.phase[ctx.idx])
        return np.abs(ctx.speeds).max(axis=1) <= cfg.start_fraction * limit0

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
