"""
Gymnasium views of one ``can_sim`` env, for libraries that step one env at a time (SB3, CleanRL).

- :class:`CanEnv`: a whole task as one MDP, registered under a Gymnasium id per task
  (:data:`GYM_IDS`, e.g. ``gymnasium.make('CAN/PointMassObstacle-v0')``): the observation is
  every instance's S_i concatenated in task order (the input of a monolithic policy,
  ``can_policy.model.inference.stage_state``), the action is normalised to [-1, 1] and mapped
  linearly onto the actuator limits, the reward is the total of the terms (each term is in
  ``info['terms']``).
- :class:`CanReachEnv`: the base task (reach) only, in the robot's own action units: S_0 and
  R_0, as the SB3 comparison (can_policy/benchmarks/bench_vs_sb3.py) uses it.

Both step :class:`can_sim.fast.FastEnv`: the CAN trainer's MDP (its episodes are drawn by a
one-env batched env, its steps equal BatchedEnv.step's, can_sim/test/test_fast.py) on plain
floats, several times faster per call than a batched env of one (issue 17); they pass
``gymnasium.utils.env_checker.check_env`` without a warning for every task
(tests/test_gym_env.py), and a reset draws the initial state at ``random_level``.

Observation bounds: every S_i column is O(1) in the default configurations
(can_sim/observations.py), but velocities and clearances have no physical bound; the Box is
``[-OBS_LIMIT, OBS_LIMIT]`` so that it is finite, and an observation is clipped to it (in the
default configurations no value comes within two orders of magnitude of it).
"""

from typing import Any, Optional

import gymnasium as gym
import numpy as np

OBS_LIMIT = 1.0e3
"""Bound of every observation column (see the module docstring)."""

ROBOTS = {'point_mass': 'PointMass', 'articulated': 'Articulated'}
KINDS = {'reach': 'Reach', 'obstacle': 'Obstacle', 'door': 'Door', 'speed_limit': 'SpeedLimit',
         'force': 'Force'}


def _task_of(robot: str, kind: str) -> str:
    return f'{robot}:reach' if kind == 'reach' else f'{robot}:reach+{kind}'


GYM_IDS: dict[str, str] = {
    f'CAN/{ROBOTS[robot]}{KINDS[kind]}-v0': _task_of(robot, kind)
    for robot in ROBOTS for kind in KINDS}
"""Gymnasium id -> the task it makes (the base task and one attribute, per robot)."""


class _SingleEnv(gym.Env):
    """What both views share: the simulator, seeding, the bounded observation."""

    metadata: dict[str, Any] = {'render_modes': []}

    def __init__(self, task: str, random_level: float) -> None:
        from can_sim.fast import FastEnv
        self.sim = FastEnv(task)
        self.task = str(self.sim.spec)
        self.random_level = float(random_level)
        self._seeded = False

    def _box(self, dim: int) -> gym.spaces.Box:
        return gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (dim,), np.float64)

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode; a seed reseeds the simulator's generator."""
        super().reset(seed=seed)
        level = (options or {}).get('random_level', self.random_level)
        if seed is not None or not self._seeded:
            self.sim.reset(seed=seed, random_level=level)
            self._seeded = True
        else:
            self.sim.reset(random_level=level)
        return self._observe(), {}

    def _bounded(self, values: list) -> np.ndarray:
        """Return the observation as an array, clipped to the Box (a no-op in practice)."""
        obs = np.array(values)
        if max(values) > OBS_LIMIT or min(values) < -OBS_LIMIT:
            np.clip(obs, -OBS_LIMIT, OBS_LIMIT, out=obs)
        return obs


class CanEnv(_SingleEnv):
    """
    A whole task (``ROBOT:reach[+KIND]*``) as one Gymnasium env; see the module docstring.

    ``info`` of a step holds ``success`` and ``terms`` ({instance: reward term}); the reward
    is their sum, the StepResult's ``reward``.
    """

    def __init__(self, task: str = 'point_mass:reach', random_level: float = 1.0) -> None:
        """Build the simulator and the spaces."""
        super().__init__(task, random_level)
        low = np.asarray(self.sim.action_low, np.float64)
        high = np.asarray(self.sim.action_high, np.float64)
        self._centre = (high + low) / 2.0
        self._half = (high - low) / 2.0
        self._centre_list = self._centre.tolist()  # the same map on floats, for step()
        self._half_list = self._half.tolist()
        dim = sum(len(self.sim.state_fields(inst)) for inst in self.sim.instances)
        self.observation_space = self._box(dim)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.sim.action_dim,), np.float64)

    def _observe(self) -> np.ndarray:
        values = []
        for inst in self.sim.instances:
            values += self.sim.observe(inst)
        return self._bounded(values)

    def actuator_action(self, action) -> np.ndarray:
        """Map a normalised action in [-1, 1] onto the actuator limits (linear)."""
        return self._centre + self._half * np.asarray(action, dtype=np.float64)

    def step(self, action):
        """Apply one normalised action; return (obs, total reward, terminated, truncated, info)."""
        values = np.asarray(action, dtype=np.float64).reshape(-1).tolist()
        if len(values) != len(self._centre_list):
            raise ValueError(f'action has {len(values)} entries, expected '
                             f'{len(self._centre_list)}')
        terms, terminated, truncated, success = self.sim.step(
            [c + h * a for c, h, a in zip(self._centre_list, self._half_list, values)])
        info = {'success': success, 'terms': dict(zip(self.sim.term_names, terms))}
        return self._observe(), float(sum(terms)), terminated, truncated, info


class CanReachEnv(_SingleEnv):
    """Gymnasium env over ``can_sim.make_env(task, 1)`` for the reach attribute (S_0, R_0)."""

    def __init__(self, task: str = 'point_mass:reach', random_level: float = 1.0) -> None:
        """Build the simulator and the spaces."""
        super().__init__(task, random_level)
        self._reach = list(self.sim.term_names).index('reach')
        self.observation_space = self._box(len(self.sim.state_fields('reach')))
        self.action_space = gym.spaces.Box(np.asarray(self.sim.action_low, np.float64),
                                           np.asarray(self.sim.action_high, np.float64),
                                           dtype=np.float64)

    def _observe(self) -> np.ndarray:
        return self._bounded(self.sim.observe('reach'))

    def step(self, action):
        """Apply one action; return (obs, R_0, terminated, truncated, info)."""
        terms, terminated, truncated, success = self.sim.step(
            np.asarray(action, dtype=np.float64).reshape(-1))
        return self._observe(), terms[self._reach], terminated, truncated, {'success': success}


def register_envs() -> None:
    """Register every id of :data:`GYM_IDS` with Gymnasium (again is harmless)."""
    for env_id, task in GYM_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point='can_sim.gym_env:CanEnv', kwargs={'task': task})


register_envs()
