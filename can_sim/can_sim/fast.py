"""
One env stepped on plain Python floats: the fast path of the Gymnasium views (issue 17).

Why it exists: a :class:`can_sim.BatchedEnv` of one env spends 25 to 60 us a step in numpy
calls on one-row arrays (every ufunc call costs about a microsecond, whatever its size) beside
4 to 12 us of MuJoCo, and a library that steps one env a call (SB3, CleanRL) pays that on every
step. :class:`FastEnv` keeps the physics (one ``MjData``, ``mj_step`` with ``nstep =
substeps``) and does the rest of a step (planar kinematics, moving obstacles, the door schedule
and its panel, the speed limit, the reward terms, every S_i) on floats.

What it does not do is draw episodes: a reset is delegated to a one-env BatchedEnv (its
generator, its feasibility redraws), and the episode it drew is copied in, so the episodes are
the batched env's, draw for draw. A step is BatchedEnv.step's MDP: can_sim/test/test_fast.py
steps both side by side on every kind of task with the same actions and requires the same
observations, terms and flags (to 1e-9: libm's and numpy's sin may differ in the last bit).
Geometry follows can_sim.geometry (its docstrings define it); the formulas are repeated here
in scalar form, term for term, so that the two agree to the rounding.
"""

import math
from typing import Optional

from can_sim import attributes as attrs
from can_sim.config import EnvConfig
from can_sim.env import make_env
from can_sim.geometry import DOOR_HALF_LENGTH
from can_sim.robots import PANEL_PARK_Z
import mujoco
import numpy as np


def _pt_seg(px, py, ax, ay, bx, by):
    """Distance from point p to segment [a, b] (geometry.point_segment_distance)."""
    abx, aby = bx - ax, by - ay
    apx, apy = px - ax, py - ay
    den = abx * abx + aby * aby
    t = (apx * abx + apy * aby) / (den if den > 0.0 else 1.0)
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    dx, dy = apx - t * abx, apy - t * aby
    return math.sqrt(dx * dx + dy * dy)


def _pt_rect(px, py, x0, y0, x1, y1):
    """Distance from point p to the rectangle [x0, x1] x [y0, y1] (0 inside)."""
    gx = max(max(x0 - px, px - x1), 0.0)
    gy = max(max(y0 - py, py - y1), 0.0)
    return math.sqrt(gx * gx + gy * gy)


def _axis(a, d, lo, hi):
    """Liang-Barsky entry and exit parameters of one axis."""
    if d == 0.0:
        inside = lo <= a <= hi
        return (0.0, 1.0) if inside else (math.inf, -math.inf)
    t1, t2 = (lo - a) / d, (hi - a) / d
    return min(t1, t2), max(t1, t2)


def _seg_rect(ax, ay, bx, by, x0, y0, x1, y1):
    """Distance between segment [a, b] and a rectangle (geometry.segment_rect_distance)."""
    in_x, out_x = _axis(ax, bx - ax, x0, x1)
    in_y, out_y = _axis(ay, by - ay, y0, y1)
    if max(max(in_x, in_y), 0.0) <= min(min(out_x, out_y), 1.0):
        return 0.0
    d = min(_pt_rect(ax, ay, x0, y0, x1, y1), _pt_rect(bx, by, x0, y0, x1, y1))
    for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        d = min(d, _pt_seg(cx, cy, ax, ay, bx, by))
    return d


def _door_point(x, y, wx, th, lo, hi, is_open):
    """Point robot to the door's blocking boxes (geometry.door_distance, point branch)."""
    h2 = 2.0 * DOOR_HALF_LENGTH
    gx = max(abs(x - wx) - 0.5 * th, 0.0)
    if is_open:
        g_lower = max(max(y - lo, lo - h2 - y), 0.0)
        g_upper = max(max(hi - y, y - hi - h2), 0.0)
        gy = min(g_lower, g_upper)
    else:
        gy = max(max(y - hi - h2, lo - h2 - y), 0.0)
    return math.hypot(gx, gy)


def _door_segment(cap, wx, th, lo, hi, is_open):
    """Capsule segment to the door's blocking boxes (geometry.door_distance)."""
    h2 = 2.0 * DOOR_HALF_LENGTH
    x0, x1 = wx - 0.5 * th, wx + 0.5 * th
    d = min(_seg_rect(*cap, x0, lo - h2, x1, lo), _seg_rect(*cap, x0, hi, x1, hi + h2))
    if not is_open:
        d = min(d, _seg_rect(*cap, x0, lo, x1, hi))
    return d


class FastEnv:
    """
    One env of a task, stepped on floats (see the module docstring).

    ``reset`` draws through :attr:`batched`; ``step`` takes the action as a sequence of
    ``action_dim`` floats in actuator units and returns (terms, terminated, truncated,
    success); :meth:`observe` gives S_i as a list of floats in ``state_fields`` order.
    """

    def __init__(self, task: str, config: Optional[EnvConfig] = None):
        """Build the batched env that draws the episodes and the MjData that steps them."""
        self.batched = env = make_env(task, 1, config)
        self.spec = env.spec
        self.instances = env.instances
        self.term_names = env.term_names
        self.action_dim = env.action_dim
        self.action_low = env.action_low
        self.action_high = env.action_high
        self.config = cfg = env.config
        self.model = env.model
        self.data = mujoco.MjData(env.model)
        geom = env.geometry
        self._articulated = geom.has_base
        self._nj = len(geom.joint_names)
        self._qadr = env._qadr.tolist()
        self._vadr = env._vadr.tolist()
        self._low = env.action_low.tolist()
        self._high = env.action_high.tolist()
        self._radii = list(geom.capsule_radii)
        self._lengths = list(geom.link_lengths)
        self._half = geom.base_half_length
        self._dt = cfg.control_dt
        self._substeps = cfg.substeps
        self._kinds = [self.spec.kind_of(i) for i in self.instances]
        self._attrs = env.attributes
        self.step_count = 0
        self._loaded = False

    # -- episodes --------------------------------------------------------------------------

    def reset(self, seed: Optional[int] = None, random_level: float = 1.0) -> None:
        """Draw a new episode (a seed reseeds the generator, as BatchedEnv.reset)."""
        if seed is not None or not self._loaded:
            self.batched.reset(seed=seed, random_level=random_level)
        else:
            self.batched.reset_envs(np.ones(1, bool), random_level)
        self._load()

    def _load(self) -> None:
        """Copy the batched env's fresh episode into the MjData and the float state."""
        env = self.batched
        nq = self.model.nq
        state = env._state[0]
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.time = state[0]
        d.qpos[:] = state[1:1 + nq]
        d.qvel[:] = state[1 + nq:]
        d.qfrc_applied[:] = env._qfrc[0]
        d.mocap_pos[:] = env._mocap[0]
        self.step_count = 0
        self._target = env._target[0].tolist()
        self._target_radius = float(env._target_radius[0])
        self._params = []
        for attribute in self._attrs:
            p: tuple
            if isinstance(attribute, attrs.Obstacle):
                p = (*attribute.c0[0].tolist(), *attribute.normal[0].tolist(),
                     float(attribute.amplitude[0]), float(attribute.omega[0]),
                     float(attribute.phase[0]), float(attribute.radius[0]))
            elif isinstance(attribute, attrs.Door):
                p = (float(attribute.wall_x[0]), float(attribute.opening_low[0]),
                     float(attribute.opening_high[0]), float(attribute.period[0]),
                     float(attribute.open_duration[0]), float(attribute.phase[0]),
                     attribute.mocap_ids[2])
            elif isinstance(attribute, attrs.SpeedLimit):
                p = (float(attribute.omega[0]), float(attribute.phase[0]))
            elif isinstance(attribute, attrs.ForceDisturbance):
                onehot = [0.0] * self.action_dim
                onehot[int(attribute.joint_index[0])] = 1.0
                p = tuple(onehot) + (float(attribute.force[0]),)
            else:
                raise TypeError(f'FastEnv does not know attribute {attribute.kind!r}')
            self._params.append(p)
        self._loaded = True
        self._refresh()

    # -- stepping --------------------------------------------------------------------------

    def step(self, action):
        """Apply one action (actuator units); return (terms, terminated, truncated, success)."""
        if not self._loaded:
            raise RuntimeError('call reset() before step()')
        if len(action) != self.action_dim:
            raise ValueError(f'action has {len(action)} entries, expected {self.action_dim}')
        applied = []
        for x, lo, hi in zip(action, self._low, self._high):
            x = float(x)
            if not math.isfinite(x):
                raise ValueError('non-finite action (NaN or inf); nothing was integrated')
            applied.append(lo if x < lo else (hi if x > hi else x))
        d = self.data
        d.ctrl[:] = applied
        mujoco.mj_step(self.model, d, nstep=self._substeps)
        self.step_count += 1
        self._refresh()
        success = self._dist < self._target_radius
        terms = [1.0 if success else 0.0] + self._terms
        truncated = self.step_count >= self.config.episode_steps and not success
        self.applied_action = applied
        return terms, success, truncated, success

    def _refresh(self) -> None:
        """Kinematics, every attribute and every S_i from the MjData and the time."""
        qpos = self.data.qpos.tolist()
        qvel = self.data.qvel.tolist()
        q = [qpos[i] for i in self._qadr]
        speeds = [qvel[i] for i in self._vadr]
        nj = self._nj
        if self._articulated:
            base, base_v = q[nj], speeds[nj]
            theta = 0.0
            sx = sy = sin_sum = cos_sum = 0.0
            caps = [(base - self._half, 0.0, base + self._half, 0.0)]
            px, py = base, 0.0
            for qi, length in zip(q[:nj], self._lengths):
                theta += qi
                s, c = math.sin(theta), math.cos(theta)
                sx += -s * length
                sy += c * length
                sin_sum += length * s
                cos_sum += length * c
                nx, ny = base + sx, 0.0 + sy
                caps.append((px, py, nx, ny))
                px, py = nx, ny
            ee = (base - sin_sum, cos_sum)
            robot = q[:nj] + speeds[:nj] + [base, base_v, ee[0], ee[1]]
        else:
            ee = (q[0], q[1])
            caps = None
            robot = q + speeds
        self._ee = ee
        tx, ty = self._target
        self._dist = math.hypot(ee[0] - tx, ee[1] - ty)
        t = self.step_count * self._dt
        terms = []
        obs = {}
        for instance, kind, attribute, p in zip(self.instances[1:], self._kinds[1:],
                                                self._attrs, self._params):
            if kind == 'obstacle':
                extra, term = self._obstacle(attribute, p, t, ee, caps)
            elif kind == 'door':
                extra, term = self._door(attribute, p, t, ee, caps)
            elif kind == 'speed_limit':
                extra, term = self._speed_limit(p, t, speeds)
            else:
                extra, term = list(p), 0.0
            terms.append(term)
            obs[instance] = robot + extra
        obs[self.instances[0]] = robot + [tx, ty, tx - ee[0], ty - ee[1]]
        self._terms = terms
        self._obs = obs

    def _obstacle(self, attribute, p, t, ee, caps):
        c0x, c0y, nx, ny, amp, omega, phase, radius = p
        arg = omega * t + phase
        a_sin = amp * math.sin(arg)
        cx, cy = c0x + a_sin * nx, c0y + a_sin * ny
        a_cos = amp * omega * math.cos(arg)
        vx, vy = a_cos * nx, a_cos * ny
        if caps is None:
            r0 = self._radii[0]
            contact = math.hypot(ee[0] - cx, ee[1] - cy) < radius + r0
            clearance = _pt_seg(cx, cy, ee[0], ee[1], ee[0], ee[1]) - r0 - radius
            per = []
        else:
            dist = [_pt_seg(cx, cy, *cap) for cap in caps]
            contact = any(di - ri < radius for di, ri in zip(dist, self._radii))
            per = [di - ri - radius for di, ri in zip(dist, self._radii)]
            clearance = min(per)
        term = -self.config.obstacle.penalty if contact else 0.0
        return [cx - ee[0], cy - ee[1], vx, vy, radius, clearance] + per, term

    def _door(self, attribute, p, t, ee, caps):
        cfg = self.config.door
        wx, lo, hi, period, open_duration, phase, panel = p
        tau = (t - phase) % period
        is_open = tau < open_duration
        time_to_change = open_duration - tau if is_open else period - tau
        th = cfg.thickness
        if caps is None:
            per = [_door_point(ee[0], ee[1], wx, th, lo, hi, is_open) - self._radii[0]]
        else:
            per = [_door_segment(cap, wx, th, lo, hi, is_open) - ri
                   for cap, ri in zip(caps, self._radii)]
        contact = any(x <= cfg.contact_tolerance for x in per)
        self.data.mocap_pos[panel, 2] = PANEL_PARK_Z if is_open else 0.0
        extra = [wx - ee[0], lo - ee[1], hi - ee[1], th, 1.0 if is_open else 0.0,
                 time_to_change, min(per)]
        if caps is not None:
            extra += per
        return extra, (-cfg.penalty if contact else 0.0)

    def _speed_limit(self, p, t, speeds):
        cfg = self.config.speed_limit
        omega, phase = p
        limit = cfg.mid + cfg.amplitude * math.sin(omega * t + phase)
        v_max = max(abs(v) for v in speeds)
        term = -cfg.coefficient * max(v_max - limit, 0.0)
        return [limit, v_max, limit - v_max], term

    # -- observations ----------------------------------------------------------------------

    def observe(self, instance: str) -> list:
        """S_i of ``instance`` ('reach' gives S_0) as floats, in ``state_fields`` order."""
        if not self._loaded:
            raise RuntimeError('call reset() first')
        return self._obs[instance]

    def state_fields(self, instance: str):
        """Column names of :meth:`observe` (instance)."""
        return self.batched.state_fields(instance)
