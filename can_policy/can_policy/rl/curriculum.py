"""
Curricula over the simulator's random level (0 = fixed start near the target, 1 = whole space).

- :class:`RandomLevelCurriculum` is the CAN paper's Algorithm 1: the initial state starts near
  the goal at a small random level; finished episodes' rewards enter a queue; once the queue's
  mean passes the threshold the level is multiplied by (1 + rate) (capped at the terminal
  level) and the queue is cleared; this repeats until the terminal level.
- :class:`ReverseCurriculum` is the reverse-curriculum baseline (Florensa et al., 2017, "Reverse
  Curriculum Generation"), mapped onto the one-dimensional random level: starts begin at level 0
  next to the target; each iteration keeps the level bins whose success rate lies in
  [success_low, success_high] ("good starts"), proposes new start levels by a Brownian step from
  them, and replays a fraction of previously visited levels.
- :class:`NoCurriculum` always draws at the terminal level.

All three share one interface: ``levels(n, rng)`` gives the start levels of n resets,
``record(rewards, successes, start_levels)`` takes finished episodes, and ``step()`` ends an
iteration and returns a :class:`CurriculumLog` for the training log.
"""

import collections
from typing import Any, NamedTuple

from can_policy.rl.config import TrainConfig
import numpy as np


class CurriculumLog(NamedTuple):
    """What a curriculum did at the end of one iteration."""

    random_level: float
    """Level after this iteration's update (reverse: the frontier, the highest good start)."""
    queue_mean: float
    """Mean of the reward queue (NaN when empty; reverse: this iteration's success rate)."""
    queue_length: int
    """Episodes in the queue (reverse: episodes recorded this iteration)."""
    increased: bool
    """Whether the level went up at this iteration."""
    at_terminal: bool
    """Whether the terminal level has been reached."""


class RandomLevelCurriculum:
    """The paper's Algorithm 1 on the random level."""

    def __init__(self, initial_level: float, increase_rate: float, threshold: float,
                 queue_size: int, terminal_level: float = 1.0):
        """Start at ``initial_level`` (> 0) with an empty queue of ``queue_size`` rewards."""
        if not 0.0 < initial_level <= terminal_level:
            raise ValueError('need 0 < initial_level <= terminal_level')
        self.increase_rate = float(increase_rate)
        self.threshold = float(threshold)
        self.terminal_level = float(terminal_level)
        self.level = float(initial_level)
        self.queue: collections.deque[float] = collections.deque(maxlen=int(queue_size))

    def levels(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Start levels for ``n`` resets: all at the current random level."""
        return np.full(n, self.level)

    def record(self, rewards, successes=None, start_levels=None) -> None:
        """Append finished episodes' total rewards to the queue (oldest drop out)."""
        self.queue.extend(float(r) for r in np.ravel(rewards))

    def step(self) -> CurriculumLog:
        """
        End an iteration: if the full queue's mean passes the threshold, raise the level.

        The queue must hold ``queue_size`` episodes before the check, so a freshly cleared
        queue does not pass on a single lucky episode.
        """
        queue_mean = float(np.mean(self.queue)) if self.queue else float('nan')
        increased = False
        if (self.level < self.terminal_level and len(self.queue) == self.queue.maxlen
                and queue_mean > self.threshold):
            self.level = min(self.level * (1.0 + self.increase_rate), self.terminal_level)
            self.queue.clear()
            increased = True
        return CurriculumLog(self.level, queue_mean, len(self.queue), increased,
                             self.level >= self.terminal_level)

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state for resuming."""
        return {'level': self.level, 'queue': list(self.queue)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        self.level = float(state['level'])
        self.queue.clear()
        self.queue.extend(float(r) for r in state['queue'])


class ReverseCurriculum:
    """Reverse curriculum generation on the random level (baseline)."""

    def __init__(self, terminal_level: float = 1.0, bins: int = 20, success_low: float = 0.1,
                 success_high: float = 0.9, step: float = 0.05, replay: float = 0.3):
        """Start with one start level, 0 (next to the target)."""
        self.terminal_level = float(terminal_level)
        self.bins = int(bins)
        self.success_low = float(success_low)
        self.success_high = float(success_high)
        self.brownian_step = float(step)
        self.replay = float(replay)
        self.starts = [0.0]
        self.visited = [0.0]
        self.frontier = 0.0
        self._attempts = np.zeros(self.bins)
        self._successes = np.zeros(self.bins)

    def _bin(self, levels) -> np.ndarray:
        width = self.terminal_level / self.bins
        return np.clip((np.asarray(levels) / width).astype(int), 0, self.bins - 1)

    def levels(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Start levels: Brownian steps from good starts, plus replayed visited levels."""
        base = np.asarray(self.starts)[rng.integers(len(self.starts), size=n)]
        proposed = base + self.brownian_step * rng.standard_normal(n)
        replayed = np.asarray(self.visited)[rng.integers(len(self.visited), size=n)]
        out = np.where(rng.random(n) < self.replay, replayed, proposed)
        return np.clip(out, 0.0, self.terminal_level)

    def record(self, rewards, successes, start_levels) -> None:
        """Count finished episodes' successes per level bin of their start level."""
        bins = self._bin(start_levels)
        np.add.at(self._attempts, bins, 1.0)
        np.add.at(self._successes, bins, np.asarray(successes, dtype=np.float64))

    def step(self) -> CurriculumLog:
        """End an iteration: keep good-start bins, move the frontier, reset the counts."""
        attempted = self._attempts > 0
        rate = np.divide(self._successes, self._attempts, out=np.zeros(self.bins),
                         where=attempted)
        width = self.terminal_level / self.bins
        good = attempted & (rate >= self.success_low) & (rate <= self.success_high)
        old_frontier = self.frontier
        if good.any():
            self.starts = list((np.flatnonzero(good) + 0.5) * width)
        elif attempted.any() and (rate[attempted] > self.success_high).all():
            # Everything tried is easy: push out from the farthest level tried.
            self.starts = [float((np.flatnonzero(attempted).max() + 1.0) * width)]
        self.starts = [min(s, self.terminal_level) for s in self.starts]
        self.frontier = max(self.frontier, max(self.starts))
        self.visited.extend(self.starts)
        del self.visited[:-1000]
        total = float(self._attempts.sum())
        success_rate = float(self._successes.sum() / total) if total else float('nan')
        self._attempts[:] = 0.0
        self._successes[:] = 0.0
        return CurriculumLog(self.frontier, success_rate, int(total),
                             self.frontier > old_frontier,
                             self.frontier >= self.terminal_level - width)

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state for resuming."""
        return {'starts': list(self.starts), 'visited': list(self.visited),
                'frontier': self.frontier}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        self.starts = [float(s) for s in state['starts']]
        self.visited = [float(s) for s in state['visited']]
        self.frontier = float(state['frontier'])


class NoCurriculum:
    """Every episode starts at the terminal level."""

    def __init__(self, terminal_level: float = 1.0):
        """Fix the level."""
        self.level = float(terminal_level)

    def levels(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """All starts at the terminal level."""
        return np.full(n, self.level)

    def record(self, rewards, successes=None, start_levels=None) -> None:
        """Nothing to track."""

    def step(self) -> CurriculumLog:
        """Nothing changes."""
        return CurriculumLog(self.level, float('nan'), 0, False, True)

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state for resuming."""
        return {'level': self.level}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        self.level = float(state['level'])


def make_curriculum(config: TrainConfig):
    """Build the curriculum that ``config.curriculum`` names."""
    if config.curriculum == 'random_level':
        return RandomLevelCurriculum(config.initial_random_level, config.level_increase_rate,
                                     config.reward_threshold, config.reward_queue_size,
                                     config.terminal_random_level)
    if config.curriculum == 'reverse':
        return ReverseCurriculum(config.terminal_random_level, config.reverse_bins,
                                 config.reverse_success_low, config.reverse_success_high,
                                 config.reverse_step, config.reverse_replay)
    return NoCurriculum(config.terminal_random_level)
