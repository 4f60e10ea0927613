"""
Which action of a control step is used: the rclpy-free core behind sim_node and attribute_node.

Every control-loop message carries ``(episode, step)``. Anything on the DDS domain can publish
on an action topic (there is no DDS-Security here, README "Reliability"), so the nodes decide
per step, in the same way in lockstep and realtime mode:

- the **first valid** action of a step is used; a later one for the same step is a
  ``duplicate``, counted and never applied;
- an action of the wrong size or with NaN/inf is rejected (``wrong size``, ``not finite``)
  and does not take the step's slot: a valid one that comes after it still wins;
- an action for another step is rejected (``wrong step``) without touching the step in
  progress, however far ahead it claims to be: only the robot state (sim_node's own output)
  moves a node's notion of the current step.

:class:`StepGate` is sim_node's single slot (the awaited step); :class:`StepPairer` is an
attribute module's bounded buffer that pairs robot state, attribute state and upstream action
of a step. :class:`Rejections` counts what both refuse, by reason, and rate-limits the log
lines, so that a flood costs a counter increment per message, not a log call.
"""

import collections
import dataclasses
import math
from typing import Any, Callable, Optional, Sequence

Key = tuple[int, int]
"""(episode, step) of a control step."""

WRONG_STEP = 'wrong step'
WRONG_SIZE = 'wrong size'
NOT_FINITE = 'not finite'
DUPLICATE = 'duplicate'
REASONS = (WRONG_STEP, WRONG_SIZE, NOT_FINITE, DUPLICATE)
"""Why an action is refused: the keys of :attr:`Rejections.by_reason`."""


class Rejections:
    """
    Counts refused messages by reason; says when to log.

    The first ``log_first`` are each logged; after that, :meth:`due` returns at most one
    summary line per ``period`` s (of the clock ``now``), naming the count since the last one.
    """

    def __init__(self, now: Callable[[], float], log_first: int = 10,
                 period: float = 1.0) -> None:
        self.now = now
        self.log_first = log_first
        self.period = period
        self.total = 0
        self.by_reason: dict[str, int] = {}
        self._since_log = 0
        self._last_log = -math.inf
        self.last = ''
        """Text of the latest refusal."""

    def add(self, reason: str, text: Callable[[], str]) -> Optional[str]:
        """Count one refusal; return the line to log now, or None (``text`` is built lazily)."""
        self.total += 1
        self.by_reason[reason] = self.by_reason.get(reason, 0) + 1
        self._since_log += 1
        if self.total <= self.log_first:
            self.last = text()
            self._since_log = 0
            self._last_log = self.now()
            return self.last
        now = self.now()
        if now - self._last_log < self.period:
            return None
        self.last = text()
        line = (f'{self._since_log} refused in the last {now - self._last_log:.1f} s '
                f'({self.describe()} in all); latest: {self.last}')
        self._since_log = 0
        self._last_log = now
        return line

    def describe(self) -> str:
        """Return ``reason: n, ...`` sorted by reason."""
        return ', '.join(f'{k}: {v}' for k, v in sorted(self.by_reason.items()))


def check_values(values: Sequence[float], action_dim: int) -> str:
    """Return '' for a well-formed action, else the reason (WRONG_SIZE or NOT_FINITE)."""
    if len(values) != action_dim:
        return WRONG_SIZE
    if not all(math.isfinite(v) for v in values):
        return NOT_FINITE
    return ''


def values_text(values: Sequence[float], action_dim: int) -> str:
    """Say what is wrong with a malformed action (built only when it is logged)."""
    if len(values) != action_dim:
        return f'{len(values)} values, the robot takes {action_dim}'
    return f'not finite: {list(values)}'


class StepGate:
    """
    sim_node's slot for the awaited step: the first valid action for it wins.

    :meth:`await_step` names the awaited step, :meth:`offer` judges each incoming action,
    :meth:`take` hands the winner to the physics (or None) and closes the slot. Actions for
    the steps answered most recently are counted as duplicates, the rest as wrong steps.
    """

    def __init__(self, action_dim: int, rejections: Rejections, remember: int = 64) -> None:
        self.action_dim = action_dim
        self.rejections = rejections
        self.awaiting: Optional[Key] = None
        self.winner: Optional[tuple[float, ...]] = None
        self._last_text: Optional[Callable[[], str]] = None
        self._answered: collections.deque[Key] = collections.deque(maxlen=remember)
        self._answered_set: set[Key] = set()

    def await_step(self, key: Key) -> None:
        """Await the action of step ``key``."""
        self.awaiting = key
        self.winner = None
        self._last_text = None

    @property
    def last_reason(self) -> str:
        """Text of the latest refusal since the awaited step opened ('' if none)."""
        return self._last_text() if self._last_text is not None else ''

    def _refuse(self, reason: str, text: Callable[[], str]) -> tuple[bool, Optional[str]]:
        self._last_text = text
        return False, self.rejections.add(reason, text)

    def offer(self, episode: int, step: int, values: Sequence[float],
              source: str = '') -> tuple[bool, Optional[str]]:
        """
        Judge one action; return (it is the awaited step's winner, line to log or None).

        ``source`` (the publishing module's name) is only used in log text.
        """
        key = (episode, step)
        awaiting = self.awaiting
        if key != awaiting:
            if key in self._answered_set:
                reason = check_values(values, self.action_dim)
                if reason:  # malformed first: the reason that says more
                    return self._refuse(reason, lambda: (
                        f'action: {values_text(values, self.action_dim)}'))
                return self._refuse(DUPLICATE, lambda: (
                    f'late duplicate for episode {episode} step {step} from {source!r}: the '
                    'first valid action of that step was applied'))
            return self._refuse(WRONG_STEP, lambda: (
                f'action for episode {episode} step {step} from {source!r}, current is '
                + ('none' if awaiting is None else f'episode {awaiting[0]} step {awaiting[1]}')))
        reason = check_values(values, self.action_dim)
        if reason:
            return self._refuse(reason, lambda: f'action: {values_text(values, self.action_dim)}')
        if self.winner is not None:
            return self._refuse(DUPLICATE, lambda: (
                f'second action for episode {episode} step {step} from {source!r}: the '
                'first valid one is kept'))
        self.winner = tuple(float(v) for v in values)
        return True, None

    def take(self) -> Optional[tuple[float, ...]]:
        """Close the awaited step; return its winning action, or None (fall back)."""
        winner = self.winner
        if self.awaiting is not None and winner is not None:
            if len(self._answered) == self._answered.maxlen:
                self._answered_set.discard(self._answered[0])
            self._answered.append(self.awaiting)
            self._answered_set.add(self.awaiting)
        self.awaiting = None
        self.winner = None
        return winner


@dataclasses.dataclass
class _Slot:
    """What has arrived for one step."""

    state: Any = None
    attribute: Any = None
    upstream: Any = None
    prepared: Any = None
    """What the owner computed from the states while the upstream action was on its way."""


class StepPairer:
    """
    An attribute module's buffer: robot state + attribute state + upstream action per step.

    The newest robot state defines the current step. Partners are kept for at most
    ``window`` steps behind it and ``ahead`` steps before it (a partner may overtake the
    state on its way); a message outside that range is refused as a wrong step and changes
    nothing, so a message claiming a step far ahead never evicts the step in progress. The
    buffer holds at most ``window + ahead + 1`` steps: one slot per step, the first valid
    upstream action of a step wins.
    """

    def __init__(self, action_dim: int, needs_attribute: bool, needs_upstream: bool,
                 rejections: Rejections, window: int = 64, ahead: int = 4) -> None:
        self.action_dim = action_dim
        self.needs_attribute = needs_attribute
        self.needs_upstream = needs_upstream
        self.rejections = rejections
        self.window = window
        self.ahead = ahead
        self.current: Optional[Key] = None
        self.slots: dict[Key, _Slot] = {}
        self.dropped = 0
        """Steps given up unpaired (fell out of the window)."""
        self._answered: collections.deque[Key] = collections.deque(maxlen=window)
        self._answered_set: set[Key] = set()

    def _in_range(self, key: Key) -> bool:
        current = self.current
        if current is None:
            # Before the first state: keep the first few steps that arrive, drop nothing.
            return key in self.slots or len(self.slots) <= self.ahead
        episode, step = key
        if episode == current[0]:
            return current[1] - self.window <= step <= current[1] + self.ahead
        # The first steps of the next episode may overtake its first state.
        return episode == current[0] + 1 and step <= self.ahead

    def add_state(self, key: Key, msg: Any) -> Optional[_Slot]:
        """
        Keep the robot state of ``key`` (the current step now); return the slot if complete.

        The simulator's states come in order; one for an earlier step than the current one
        means it restarted its numbering (a new sim_node): what was kept is dropped.
        """
        if self.current is not None and key < self.current:
            self._answered.clear()
            self._answered_set.clear()
            self.dropped += len(self.slots)
            self.slots.clear()
        self.current = key
        self._prune()
        if key in self._answered_set:
            return None
        slot = self.slots.setdefault(key, _Slot())
        slot.state = msg
        return self._complete(key)

    def close(self, key: Key) -> None:
        """Nothing is answered for ``key`` (an episode's final state): forget its partners."""
        self.slots.pop(key, None)
        self._remember(key)

    def add_attribute(self, key: Key, msg: Any) -> Optional[_Slot]:
        """Keep the attribute state of ``key``; return the slot when the step is complete."""
        if key in self._answered_set or not self._in_range(key):
            return None
        slot = self.slots.setdefault(key, _Slot())
        slot.attribute = msg
        return self._complete(key)

    def add_upstream(self, key: Key, values: Sequence[float], msg: Any,
                     source: str = '') -> tuple[Optional[_Slot], Optional[str]]:
        """Judge an upstream action; return (the complete slot or None, line to log or None)."""
        episode, step = key
        reason = check_values(values, self.action_dim)
        if reason and (key in self._answered_set or self._in_range(key)):
            return None, self.rejections.add(reason, lambda: (
                f'malformed upstream action for episode {episode} step {step} from '
                f'{source!r}: {values_text(values, self.action_dim)}; not passed on'))
        if key in self._answered_set or (key in self.slots
                                         and self.slots[key].upstream is not None):
            return None, self.rejections.add(DUPLICATE, lambda: (
                f'upstream action for episode {episode} step {step} from {source!r} after the '
                'first valid one: not used'))
        if not self._in_range(key):
            current = self.current
            return None, self.rejections.add(WRONG_STEP, lambda: (
                f'upstream action for episode {episode} step {step} from {source!r}, '
                f'current is episode {current[0]} step {current[1]}' if current else
                f'upstream action for episode {episode} step {step} from {source!r} before '
                'any robot state'))
        slot = self.slots.setdefault(key, _Slot())
        slot.upstream = msg
        return self._complete(key), None

    def waiting_for_upstream(self, key: Key) -> Optional[_Slot]:
        """Return the slot of ``key`` if it has its states and lacks only the upstream action."""
        slot = self.slots.get(key)
        if slot is None or slot.state is None or slot.upstream is not None or (
                self.needs_attribute and slot.attribute is None):
            return None
        return slot

    def _complete(self, key: Key) -> Optional[_Slot]:
        slot = self.slots[key]
        if slot.state is None or (self.needs_attribute and slot.attribute is None) or (
                self.needs_upstream and slot.upstream is None):
            return None
        del self.slots[key]
        self._remember(key)
        return slot

    def _remember(self, key: Key) -> None:
        if len(self._answered) == self._answered.maxlen:
            self._answered_set.discard(self._answered[0])
        self._answered.append(key)
        self._answered_set.add(key)

    def _prune(self) -> None:
        stale = [k for k in self.slots if not self._in_range(k)]
        for key in stale:
            del self.slots[key]
            self.dropped += 1
