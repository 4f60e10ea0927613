"""One environment behind plain-vector calls, for a ROS node that holds a single env."""

from typing import NamedTuple, Optional

from can_sim.config import EnvConfig
from can_sim.env import make_env
import numpy as np


class SingleStepResult(NamedTuple):
    """Outcome of one control step of the single env."""

    reward: float
    """Total reward, == sum(terms.values())."""
    terms: dict[str, float]
    """Reward term of each instance, in ``env.term_names`` order."""
    terminated: bool
    truncated: bool
    success: bool
    applied_action: np.ndarray
    """(action_dim,) the action after clipping."""


class SingleEnv:
    """
    A :class:`can_sim.BatchedEnv` with num_envs = 1 and unbatched inputs and outputs.

    ``batched`` is the underlying env: its records (N = 1) are what a node publishes.
    """

    def __init__(self, task: str, config: Optional[EnvConfig] = None):
        self.batched = make_env(task, num_envs=1, config=config)
        self.spec = self.batched.spec
        self.instances = self.batched.instances
        self.term_names = self.batched.term_names
        self.action_dim = self.batched.action_dim

    def reset(self, seed: Optional[int] = None, random_level: float = 1.0
              ) -> dict[str, np.ndarray]:
        """Start a new episode; return {instance: S_i (d_i,)}."""
        self.batched.reset(seed=seed, random_level=random_level)
        return self.observe_all()

    def step(self, action) -> SingleStepResult:
        """Apply ``action`` (action_dim,) for one control step."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.action_dim,):
            raise ValueError(f'action has shape {a.shape}, expected ({self.action_dim},)')
        r = self.batched.step(a[None, :])
        return SingleStepResult(
            reward=float(r.reward[0]),
            terms={n: float(v) for n, v in zip(self.term_names, r.terms[0])},
            terminated=bool(r.terminated[0]), truncated=bool(r.truncated[0]),
            success=bool(r.success[0]), applied_action=r.applied_action[0].copy())

    def observe(self, instance: str) -> np.ndarray:
        """S_i (d_i,) of ``instance``."""
        return self.batched.observe(instance)[0]

    def observe_all(self) -> dict[str, np.ndarray]:
        """{instance: S_i (d_i,)}."""
        return {k: v[0] for k, v in self.batched.observe_all().items()}

    @property
    def episode(self) -> int:
        """Index of the current episode."""
        return int(self.batched.episode[0])

    @property
    def step_count(self) -> int:
        """Control step within the episode."""
        return int(self.batched.step_count[0])
