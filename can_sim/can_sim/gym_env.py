"""
A Gymnasium view of one ``can_sim`` env, for baselines such as Stable-Baselines3.

:class:`CanReachEnv` exposes the base task (reach) of one environment: the observation is S_0
(``observe('reach')``), the action is the robot's action vector, the reward is the reach term
R_0, and ``terminated`` / ``truncated`` are passed through. Every reset draws the initial state
at ``random_level``. It wraps the same simulator core as the CAN trainer (a batched env with
num_envs = 1), so the two see the same MDP.
"""

from typing import Optional

import gymnasium as gym
import numpy as np


class CanReachEnv(gym.Env):
    """Gymnasium env over ``can_sim.make_env(task, 1)`` for the reach attribute."""

    metadata = {'render_modes': []}

    def __init__(self, task: str = 'point_mass:reach', random_level: float = 1.0):
        """Build the simulator and the spaces."""
        import can_sim
        self.sim = can_sim.make_env(task, 1)
        self.random_level = float(random_level)
        self._reach = list(self.sim.term_names).index('reach')
        dim = len(self.sim.state_fields('reach'))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float64)
        self.action_space = gym.spaces.Box(np.asarray(self.sim.action_low, np.float64),
                                           np.asarray(self.sim.action_high, np.float64),
                                           dtype=np.float64)
        self._seeded = False

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode; a seed reseeds the simulator's generator."""
        super().reset(seed=seed)
        level = (options or {}).get('random_level', self.random_level)
        if seed is not None or not self._seeded:
            self.sim.reset(seed=seed, random_level=level)
            self._seeded = True
        else:
            self.sim.reset_envs(np.ones(1, bool), level)
        return self.sim.observe('reach')[0].copy(), {}

    def step(self, action):
        """Apply one action; return (obs, R_0, terminated, truncated, info)."""
        result = self.sim.step(np.asarray(action, dtype=np.float64).reshape(1, -1))
        obs = self.sim.observe('reach')[0].copy()
        info = {'success': bool(result.success[0])}
        return (obs, float(result.terms[0, self._reach]), bool(result.terminated[0]),
                bool(result.truncated[0]), info)
