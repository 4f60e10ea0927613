"""
Fixtures of the can_policy tests: a tiny numpy stand-in for ``can_sim.make_env``.

The stand-in follows docs/core_api.md.

A 2-D point mass (velocity-damped, force-driven) reaching a target, optionally with static
circular obstacles. It lets the trainer's tests run fast and without MuJoCo; the tests that use
the real simulator live beside them and skip while ``can_sim`` is not importable. (The
repository's conftest.py makes ``import can_policy`` give the real package.)
"""

import dataclasses
from typing import NamedTuple

import numpy as np
import pytest


@dataclasses.dataclass(frozen=True)
class FakeSpec:
    """Parsed task, as can_sim.TaskSpec."""

    robot: str
    kinds: tuple[str, ...]
    instances: tuple[str, ...]

    def __str__(self):
        """Task string."""
        return f'{self.robot}:' + '+'.join(('reach',) + self.kinds)


class FakeStep(NamedTuple):
    """As can_sim's StepResult."""

    reward: np.ndarray
    terms: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    success: np.ndarray
    applied_action: np.ndarray


class FakeEnv:
    """Batched point-mass reach (+ obstacle) env with the contract's interface."""

    action_dim = 2
    action_low = np.array([-1.0, -1.0])
    action_high = np.array([1.0, 1.0])
    episode_steps = 40
    dt = 0.1

    def __init__(self, task: str = 'point_mass:reach', num_envs: int = 1):
        """Parse the task and allocate the state of ``num_envs`` envs."""
        robot, _, attrs = task.partition(':')
        kinds = tuple(attrs.split('+')[1:])
        instances = ('reach',) + tuple(f'{k}_{i}' for i, k in enumerate(kinds))
        self.spec = FakeSpec(robot, kinds, instances)
        self.instances = instances
        self.term_names = instances
        self.num_envs = num_envs
        self.config = None
        self.pos = np.zeros((num_envs, 2))
        self.vel = np.zeros((num_envs, 2))
        self.target = np.zeros((num_envs, 2))
        self.obstacles = np.zeros((num_envs, len(kinds), 2))
        self.random_level = np.zeros(num_envs)
        self.step_count = np.zeros(num_envs, int)
        self.episode = np.zeros(num_envs, int)
        self.rngs = [np.random.default_rng(k) for k in range(num_envs)]

    def state_fields(self, instance):
        """Column names of S_i."""
        robot = ('x', 'y', 'vx', 'vy')
        if instance == 'reach':
            return robot + ('target_x', 'target_y')
        return robot + ('obstacle_x', 'obstacle_y')

    def reset(self, seed=None, random_level=1.0):
        """Reset every env, seeding one generator per env."""
        if seed is not None:
            children = np.random.SeedSequence(seed).spawn(self.num_envs)
            self.rngs = [np.random.default_rng(c) for c in children]
        self.reset_envs(np.ones(self.num_envs, bool), random_level)

    def reset_envs(self, mask, random_level):
        """Reset the masked envs at their random levels."""
        levels = np.broadcast_to(np.asarray(random_level, dtype=np.float64), (self.num_envs,))
        for k in np.flatnonzero(mask):
            rng = self.rngs[k]
            level = levels[k]
            self.pos[k] = np.array([-0.3, 0.0]) + level * (rng.uniform(-1, 1, 2) - [-0.3, 0.0])
            self.vel[k] = 0.0
            self.target[k] = np.array([0.3, 0.0]) + level * (rng.uniform(-1, 1, 2) - [0.3, 0.0])
            for j in range(len(self.spec.kinds)):
                self.obstacles[k, j] = 0.5 * (self.pos[k] + self.target[k])
            self.random_level[k] = level
            self.step_count[k] = 0
            self.episode[k] += 1

    def observe(self, instance):
        """S_i of every env, (N, d_i)."""
        robot = np.concatenate([self.pos, self.vel], axis=1)
        if instance == 'reach':
            return np.concatenate([robot, self.target], axis=1)
        j = self.instances.index(instance) - 1
        return np.concatenate([robot, self.obstacles[:, j]], axis=1)

    def step(self, action):
        """Integrate one control step."""
        action = np.asarray(action, dtype=np.float64)
        bad = ~np.isfinite(action).all(1)
        if bad.any():
            raise ValueError(f'non-finite action in env {int(np.flatnonzero(bad)[0])}')
        applied = np.clip(action, self.action_low, self.action_high)
        self.vel = 0.8 * self.vel + self.dt * 4.0 * applied
        self.pos = np.clip(self.pos + self.dt * self.vel, -1.0, 1.0)
        self.step_count += 1
        dist = np.linalg.norm(self.pos - self.target, axis=1)
        success = dist < 0.1
        terms = np.zeros((self.num_envs, len(self.instances)))
        terms[:, 0] = -dist * 0.1 + 1.0 * success
        for j in range(len(self.spec.kinds)):
            gap = np.linalg.norm(self.pos - self.obstacles[:, j], axis=1)
            terms[:, j + 1] = -0.3 * (gap < 0.1)
        truncated = (self.step_count >= self.episode_steps) & ~success
        return FakeStep(terms.sum(1), terms, success.copy(), truncated, success.copy(), applied)


@pytest.fixture
def fake_env_factory():
    """Return a factory with the signature of ``can_sim.make_env`` that builds FakeEnvs."""
    def make(task='point_mass:reach', num_envs=1):
        return FakeEnv(task, num_envs)
    return make
