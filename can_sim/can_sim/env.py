"""
Batched CAN environment: N envs of one task stepped together (docs/core_api.md).

Physics runs in MuJoCo through one persistent ``mujoco.rollout.Rollout`` on the calling thread:
each control step is a rollout of ``substeps`` physics steps for all N envs at once, with the
action, the force disturbances (mjSTATE_QFRC_APPLIED) and the attribute bodies
(mjSTATE_MOCAP_POS) held constant over the step. Warm-starting is disabled in the MJCF, so an
env's trajectory depends only on its own state, its actions and its own generator: one seed
gives bit-identical runs. The attributes (rewards, contacts, moving obstacles, the door schedule)
are numpy code vectorised over the envs.

The episode of an env ends when the end effector enters the target zone (``terminated`` and
``success``) or when its step count reaches ``EnvConfig.episode_steps`` (``truncated``, never
both). There is no auto-reset: read ``observe()`` for the final state, then ``reset_envs``.
Stepping an ended env continues its episode.
"""

from typing import NamedTuple, Optional, Union

from can_sim import attributes as attrs
from can_sim.config import default_config, EnvConfig
from can_sim.observations import observation_from_records, state_fields
from can_sim.records import RobotRecord
from can_sim.robots import build_model, capsules, end_effector, robot_geometry
from can_sim.task import BASE, TaskSpec
import mujoco
from mujoco import rollout as mj_rollout
import numpy as np

CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
                   | mujoco.mjtState.mjSTATE_MOCAP_POS)
"""What the rollout's control vector sets at every physics step: ctrl, qfrc_applied, mocap_pos."""

STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
"""The rollout's state vector: time, qpos, qvel (the robots have no act, history or plugins)."""

MAX_RESAMPLES = 100
"""Redraws of a start that lies too close to its target before keeping it as it is."""


class StepResult(NamedTuple):
    """Outcome of one control step of every env."""

    reward: np.ndarray
    """(N,) total reward, == terms.sum(1)."""
    terms: np.ndarray
    """(N, T) reward terms in ``env.term_names`` order."""
    terminated: np.ndarray
    """(N,) bool: the target was reached."""
    truncated: np.ndarray
    """(N,) bool: the time limit was hit (and the target was not reached)."""
    success: np.ndarray
    """(N,) bool: the task's success condition holds after the step."""
    applied_action: np.ndarray
    """(N, action_dim) the action after clipping to the actuator limits."""


class BatchedEnv:
    """N environments of one task, numpy in and out (see the module docstring)."""

    def __init__(self, spec: TaskSpec, num_envs: int = 1, config: Optional[EnvConfig] = None):
        if int(num_envs) < 1:
            raise ValueError(f'num_envs must be >= 1, got {num_envs}')
        self.spec = spec
        self.config = config if config is not None else default_config(spec.robot)
        self.num_envs = n = int(num_envs)
        self.geometry = geom = robot_geometry(spec.robot)
        _check_config(self.config, geom)
        self.instances = spec.instances
        self.term_names = spec.instances
        self.action_dim = geom.action_dim
        self.action_low = np.asarray(geom.action_low)
        self.action_high = np.asarray(geom.action_high)
        self.control_dt = self.config.control_dt

        self.model = model = build_model(spec, self.config)
        self._data = mujoco.MjData(model)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in geom.state_joints])
        self._vadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in geom.state_joints])
        self._dof_of_action = [int(model.jnt_dofadr[model.joint(j).id])
                               for j in geom.action_joints]
        self._actuator_ids = [model.actuator(a).id for a in geom.action_names]
        # Columns of the rollout state (time, qpos, qvel) in robot-state order: a plain slice
        # (a view, cheaper than fancy indexing) when they are contiguous.
        self._qcols = _as_slice(1 + self._qadr)
        self._vcols = _as_slice(1 + model.nq + self._vadr)
        nu, nv, nmocap = model.nu, model.nv, model.nmocap
        nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        ncontrol = mujoco.mj_stateSize(model, CONTROL_SPEC)
        if nstate != 1 + model.nq + nv or ncontrol != nu + nv + 3 * nmocap:
            raise RuntimeError('unexpected MuJoCo state layout')
        if self._actuator_ids != list(range(nu)):
            raise RuntimeError('actuators must be declared in action order')
        self._state = np.zeros((n, nstate))
        self._row = np.zeros((n, ncontrol))
        self._ctrl = self._row[:, :nu]
        self._qfrc = self._row[:, nu:nu + nv]
        self._mocap = self._row[:, nu + nv:].reshape(n, nmocap, 3)
        if not np.shares_memory(self._mocap, self._row):
            raise RuntimeError('mocap view does not alias the control row')
        self._control = np.zeros((n, self.config.substeps, ncontrol))
        self._out = np.zeros((n, self.config.substeps, nstate))
        self._models = [model] * n
        self._datas = [self._data]
        self._rollout = mj_rollout.Rollout(nthread=0)
        self._target_mocap = int(model.body('target').mocapid[0])
        self._obstacle_cache = None

        self.attributes = []
        counts = {k: spec.kinds.count(k) for k in spec.kinds}
        seen: dict[str, int] = {}
        for kind, instance in zip(spec.kinds, spec.instances[1:]):
            k = seen.get(kind, 0)
            seen[kind] = k + 1
            cls = attrs.ATTRIBUTE_CLASSES[kind]
            extra = {}
            if kind == 'obstacle':
                extra['mocap_id'] = int(model.body(instance).mocapid[0])
            elif kind == 'door':
                extra['mocap_ids'] = tuple(int(model.body(f'{instance}_{p}').mocapid[0])
                                           for p in ('lower', 'upper', 'panel'))
            self.attributes.append(cls(instance, k, counts[kind], n, geom, self.config,
                                       **extra))
        self._by_instance = {a.instance: a for a in self.attributes}
        self.feasibility_checks = {a.instance: 0 for a in self.attributes}
        """Per attribute instance: episodes drawn and checked since the env was built."""
        self.infeasible_draws = {a.instance: 0 for a in self.attributes}
        """Per attribute instance: drawn episodes it found infeasible (and were drawn again)."""
        self._doors = [a for a in self.attributes if a.kind == 'door']
        self._forces = [a for a in self.attributes if a.kind == 'force']
        self._num_robot_uniforms = 2 * len(geom.state_joints) + 2
        self._num_attr_uniforms = sum(a.num_uniforms for a in self.attributes)

        self._zeros = np.zeros(n)
        self._target = np.zeros((n, 2))
        self._target_radius = np.full(n, self.config.target_radius)
        self._terms = np.zeros((n, len(self.term_names)))
        self._rngs = None
        self.random_level = np.zeros(n)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.episode = np.full(n, -1, dtype=np.int64)
        self._kin = None

    # -- public API ------------------------------------------------------------------------

    @property
    def sim_time(self) -> np.ndarray:
        """(N,) simulated time since each env's reset, s (step_count * control period)."""
        return self.step_count * self.control_dt

    def state_fields(self, instance: str):
        """Column names of ``observe(instance)``."""
        return state_fields(self.spec.kind_of(instance), self.spec.robot)

    def reset(self, seed: Optional[int] = None, random_level: Union[float, np.ndarray] = 1.0,
              same_episode: bool = False) -> None:
        """
        Reset every env; a seed reseeds one generator per env (SeedSequence.spawn).

        With ``same_episode`` every env's generator is seeded alike instead, so all N envs
        draw the same episode (robot start, target, attributes): N copies of one episode, for
        sampling many action sequences from one initial state (tools/feasibility_probe.py).
        """
        if same_episode:
            if seed is None:
                raise ValueError('same_episode needs a seed')
            self._rngs = [np.random.default_rng(np.random.SeedSequence(seed))
                          for _ in range(self.num_envs)]
        elif seed is not None or self._rngs is None:
            children = np.random.SeedSequence(seed).spawn(self.num_envs)
            self._rngs = [np.random.default_rng(c) for c in children]
        self._reset_idx(np.arange(self.num_envs), self._levels(random_level))

    def reset_envs(self, mask: np.ndarray, random_level: Union[float, np.ndarray] = 1.0) -> None:
        """Reset the envs where ``mask`` (N,) is true, each with its own generator."""
        if self._rngs is None:
            raise RuntimeError('call reset() before reset_envs()')
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != bool:
            raise ValueError(f'mask must be a bool array of shape ({self.num_envs},), '
                             f'got {mask.dtype} {mask.shape}')
        idx = np.flatnonzero(mask)
        if idx.size:
            self._reset_idx(idx, self._levels(random_level)[idx])

    def step(self, action: np.ndarray) -> StepResult:
        """Apply ``action`` (N, action_dim) for one control step of every env."""
        if self._kin is None:
            raise RuntimeError('call reset() before step()')
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.num_envs, self.action_dim):
            raise ValueError(f'action has shape {a.shape}, expected '
                             f'({self.num_envs}, {self.action_dim}) for {self.spec.robot}')
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1)).tolist()
            raise ValueError(f'non-finite action (NaN or inf) in env index {bad}; '
                             'nothing was integrated')
        applied = np.minimum(np.maximum(a, self.action_low), self.action_high)
        self._ctrl[:] = applied
        self._control[:] = self._row[:, None, :]
        self._rollout.rollout(self._models, self._datas, self._state, self._control,
                              control_spec=CONTROL_SPEC, skip_checks=True,
                              nstep=self.config.substeps, state=self._out,
                              initial_warmstart=None, sensordata=None)
        self._state[:] = self._out[:, -1]
        self.step_count += 1
        self._refresh()

        terms = self._terms
        ee = self._kin.ee
        dist = np.hypot(ee[:, 0] - self._target[:, 0], ee[:, 1] - self._target[:, 1])
        success = dist < self._target_radius
        terms[:, 0] = success
        for j, attribute in enumerate(self.attributes, start=1):
            terms[:, j] = attribute.term()
        truncated = (self.step_count >= self.config.episode_steps) & ~success
        return StepResult(reward=terms.sum(axis=1), terms=terms.copy(),
                          terminated=success.copy(), truncated=truncated, success=success,
                          applied_action=applied)

    def observe(self, instance: str) -> np.ndarray:
        """S_i (N, d_i) of ``instance`` ('reach' gives S_0)."""
        kind = self.spec.kind_of(instance)
        attr_rec = None if kind == BASE else self.attribute_record(instance)
        return observation_from_records(kind, self.robot_record(), attr_rec)

    def observe_all(self) -> dict[str, np.ndarray]:
        """{instance: S_i} for every instance of the task."""
        robot_rec = self.robot_record()
        return {i: observation_from_records(self.spec.kind_of(i), robot_rec,
                                            self.attribute_record(i)) for i in self.instances}

    def robot_record(self) -> RobotRecord:
        """Return the RobotState fields of every env at the current step (copies)."""
        self._require_reset()
        k = self._kin
        return RobotRecord(
            robot=self.spec.robot, joint_names=self.geometry.joint_names,
            episode=self.episode.copy(), step=self.step_count.copy(), sim_time=self.sim_time,
            joint_positions=k.q.copy(), joint_velocities=k.qd.copy(),
            base_position=k.base.copy(), base_velocity=k.base_v.copy(),
            end_effector=k.ee.copy(), target=self._target.copy(),
            target_radius=self._target_radius.copy())

    def attribute_record(self, instance: str):
        """Return the <Kind>Record of an add-on instance (None for 'reach': see RobotRecord)."""
        self._require_reset()
        if self.spec.kind_of(instance) == BASE:
            return None
        return self._by_instance[instance].record(self.episode, self.step_count)

    def mujoco_state(self, i: int):
        """(qpos, qvel, mocap_pos) of env ``i`` for rendering, with obstacles placed."""
        self._require_reset()
        s = self._state[i]
        mocap = self._mocap.copy()
        for attribute in self.attributes:
            if attribute.kind == 'obstacle':
                attribute.write_mocap(mocap)
        mocap = mocap[i]
        nq = self.model.nq
        return s[1:1 + nq].copy(), s[1 + nq:].copy(), mocap

    # -- internals -------------------------------------------------------------------------

    def _require_reset(self) -> None:
        if self._kin is None:
            raise RuntimeError('call reset() first')

    def _levels(self, random_level) -> np.ndarray:
        level = np.broadcast_to(np.asarray(random_level, dtype=np.float64), (self.num_envs,))
        if not (np.isfinite(level).all() and (level >= 0.0).all() and (level <= 1.0).all()):
            raise ValueError(f'random_level must lie in [0, 1], got {random_level}')
        return level.copy()

    def _refresh(self) -> None:
        """Recompute the kinematics and every attribute from the MuJoCo state and the time."""
        s = self._state
        geom = self.geometry
        qpos = s[:, self._qcols]
        speeds = s[:, self._vcols]
        nj = len(geom.joint_names)
        q, qd = qpos[:, :nj], speeds[:, :nj]
        if geom.has_base:
            base, base_v = qpos[:, nj], speeds[:, nj]
            ee = end_effector(geom, q, base)
            cap_a, cap_b = capsules(geom, q, base)
        else:
            base = base_v = self._zeros
            ee = q
            cap_a = cap_b = q[:, None, :]
        self._kin = kin = attrs.Kinematics(q, qd, base, base_v, speeds, ee, cap_a, cap_b)
        t = self.sim_time
        for attribute in self.attributes:
            attribute.update(t, kin)
        for door in self._doors:
            door.write_panel(self._mocap)

    def _draw(self, idx: np.ndarray, size: int) -> np.ndarray:
        return np.stack([self._rngs[i].random(size) for i in idx]) if size else np.zeros(
            (len(idx), 0))

    def _sample_start(self, u: np.ndarray, level: np.ndarray):
        cfg = self.config
        nj = len(self.geometry.state_joints)
        lv = level[:, None]
        qpos = attrs.lerp_level(np.asarray(cfg.qpos_nominal), np.asarray(cfg.qpos_low),
                                np.asarray(cfg.qpos_high), u[:, :nj], lv)
        vmax = np.asarray(cfg.qvel_max)
        qvel = attrs.lerp_level(0.0, -vmax, vmax, u[:, nj:2 * nj], lv)
        target = attrs.lerp_level(np.asarray(cfg.target_nominal), np.asarray(cfg.target_low),
                                  np.asarray(cfg.target_high), u[:, 2 * nj:2 * nj + 2], lv)
        return qpos, qvel, target

    def _reset_idx(self, idx: np.ndarray, level: np.ndarray) -> None:
        """
        Draw new episodes for envs ``idx``: robot start, target, then every attribute.

        An episode that some attribute finds infeasible (:meth:`Attribute.feasible`) is drawn
        again, robot and attributes, from the env's own generator (at most ``MAX_RESAMPLES``
        times; the nominal episode of level 0 is feasible by construction), so the level-1
        distribution is the old one conditioned on feasibility.
        """
        pending = np.arange(len(idx))
        qpos = qvel = target = None
        for _ in range(MAX_RESAMPLES):
            sub = idx[pending]
            q, v, tgt = self._draw_start(sub, level[pending])
            if qpos is None:
                qpos, qvel, target = q, v, tgt
            else:
                qpos[pending], qvel[pending], target[pending] = q, v, tgt
            ctx = self._reset_context(sub, level[pending], q, v, tgt)
            u_attr = self._draw(sub, self._num_attr_uniforms)
            col = 0
            ok = np.ones(len(sub), bool)
            for attribute in self.attributes:
                attribute.reset(ctx, u_attr[:, col:col + attribute.num_uniforms])
                col += attribute.num_uniforms
                feasible = attribute.feasible(ctx)
                self.feasibility_checks[attribute.instance] += len(sub)
                self.infeasible_draws[attribute.instance] += int((~feasible).sum())
                ok &= feasible
            pending = pending[~ok & (level[pending] > 0.0)]
            if not pending.size:
                break

        s = self._state
        s[idx] = 0.0
        nq = self.model.nq
        s[idx[:, None], 1 + self._qadr[None, :]] = qpos
        s[idx[:, None], 1 + nq + self._vadr[None, :]] = qvel
        self._target[idx] = target
        self._mocap[idx, self._target_mocap, :2] = target
        self._mocap[idx, self._target_mocap, 2] = -0.05
        self._qfrc[idx] = 0.0
        for force in self._forces:
            force.add_force(idx, self._qfrc, self._dof_of_action)
        self.step_count[idx] = 0
        self.episode[idx] += 1
        self.random_level[idx] = level
        self._refresh()
        for door in self._doors:
            door.write_mocap(self._mocap)

    def _draw_start(self, idx: np.ndarray, level: np.ndarray):
        """Draw (qpos, qvel, target) for envs ``idx``, the target not too close to the start."""
        geom = self.geometry
        nj = len(geom.joint_names)
        u = self._draw(idx, self._num_robot_uniforms)
        qpos, qvel, target = self._sample_start(u, level)
        for _ in range(MAX_RESAMPLES):
            ee = end_effector(geom, qpos[:, :nj], qpos[:, nj] if geom.has_base else None)
            near = np.hypot(*(ee - target).T) < self.config.min_start_distance
            redo = np.flatnonzero(near & (level > 0.0))
            if not redo.size:
                break
            u[redo] = self._draw(idx[redo], self._num_robot_uniforms)
            qpos[redo], qvel[redo], target[redo] = self._sample_start(u[redo], level[redo])
        return qpos, qvel, target

    def _reset_context(self, idx, level, qpos, qvel, target) -> attrs.ResetContext:
        """Return what the attributes read when they draw (and check) the episodes of ``idx``."""
        geom = self.geometry
        nj = len(geom.joint_names)
        base = qpos[:, nj] if geom.has_base else np.zeros(len(idx))
        ee = end_effector(geom, qpos[:, :nj], qpos[:, nj] if geom.has_base else None)
        cap_a, cap_b = capsules(geom, qpos[:, :nj], base)
        radii = np.asarray(geom.capsule_radii)
        x_extent = np.stack([np.minimum(cap_a[..., 0], cap_b[..., 0]) - radii,
                             np.maximum(cap_a[..., 0], cap_b[..., 0]) + radii], axis=-1)
        return attrs.ResetContext(
            idx, level, ee, target,
            np.stack([x_extent[..., 0].min(1), x_extent[..., 1].max(1)], 1),
            cap_a=cap_a, cap_b=cap_b, speeds=qvel)


def make_env(task: Union[str, TaskSpec], num_envs: int = 1,
             config: Optional[EnvConfig] = None) -> BatchedEnv:
    """Build a :class:`BatchedEnv` for a task string such as 'point_mass:reach+obstacle'."""
    spec = task if isinstance(task, TaskSpec) else TaskSpec.parse(task)
    return BatchedEnv(spec, num_envs=num_envs, config=config)


def _as_slice(index: np.ndarray):
    """Return ``index`` as a slice when it is a run of consecutive integers."""
    if len(index) and (np.diff(index) == 1).all():
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _check_config(cfg: EnvConfig, geom) -> None:
    n = len(geom.state_joints)
    for name in ('qpos_nominal', 'qpos_low', 'qpos_high', 'qvel_max'):
        if len(getattr(cfg, name)) != n:
            raise ValueError(f'EnvConfig.{name} needs {n} entries for {geom.name} '
                             f'({geom.state_joints}), got {len(getattr(cfg, name))}')
    if cfg.timestep <= 0.0 or cfg.substeps < 1 or cfg.episode_steps < 1:
        raise ValueError('timestep, substeps and episode_steps must be positive')
    if not 0.0 < cfg.speed_limit.amplitude < cfg.speed_limit.mid:
        raise ValueError('SpeedLimitConfig needs 0 < amplitude < mid so that L(t) > 0')
    if not 0.0 < cfg.door.open_fraction < 1.0:
        raise ValueError('DoorConfig.open_fraction must lie in (0, 1)')
