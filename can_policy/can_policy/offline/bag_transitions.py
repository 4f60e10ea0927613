"""
Rebuild one module's PPO transitions from bags recorded through the ROS graph.

A bag of a cascade run (``recorder`` with its default topic selection) holds, per control step
k of episode e: the robot state (``state/robot``), every attribute instance's state
(``state/<instance>``), every module's Action (each on its own topic, each naming its
``module``, ``instance`` and ``depth``) and sim_node's StepReward. After an episode's last step
sim_node also publishes the state it reached, flagged ``final``: the s' a time limit bootstraps
from. From these this module rebuilds, for the module that serves one instance,

    (S_j for every instance j, a_{i-1}, a^c_i (or a_0 for the base), log pi_old, R_0 + R_i,
     terminated, truncated, S'_j)

with S_j rebuilt by the simulator's own :func:`can_sim.observation_from_records`, exactly as
the module saw it. Only steps whose action the module *sampled* (``explore:=true``) carry a
usable log-probability; episodes with a fallback step (sim_node applied something else than the
cascade's action) or with a missing message are left out and counted.

Messages are decoded without rclpy, from the ``ros2msg`` schema the bag itself stores.
"""

import dataclasses
import os
from typing import Any, NamedTuple, Optional, Sequence, Union

from can_bag import open_bag
from can_bag.upgrade import decoder_for, DefinitionError
from can_sim.interfaces import KIND_OF_MESSAGE, observation_from_messages, ROBOT_STATE
from can_sim.task import BASE, TaskSpec
import numpy as np

Key = tuple[int, int]
"""(episode, step)."""


class _Row(NamedTuple):
    """One transition of one step, before the rows are stacked into :class:`Transitions`."""

    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    upstream_action: Optional[Sequence[float]]
    output: Sequence[float]
    log_prob: float
    reward: float
    terminated: bool
    truncated: bool
    episode: int
    module: str


class TransitionError(ValueError):
    """The bags cannot give the transitions asked for; the text says why."""


@dataclasses.dataclass(frozen=True)
class Transitions:
    """One module's transitions, in time order per episode; every array has T rows."""

    instance: str
    """Instance the module serves ('reach' for the base)."""
    module: str
    """Name of the module that acted (Action.module)."""
    obs: dict[str, np.ndarray]
    """S_j of every instance j at the step, (T, d_j)."""
    next_obs: dict[str, np.ndarray]
    """S_j of the state each step reached (before any reset), (T, d_j)."""
    upstream_action: Optional[np.ndarray]
    """a_{i-1}, (T, A); None for the base module."""
    output: np.ndarray
    """The module's sampled output: a^c_i for an attribute module, a_0 for the base, (T, A)."""
    log_prob: np.ndarray
    """log pi_old(output | input) as the module published it, (T,)."""
    reward: np.ndarray
    """R_0 + R_i of the step (R_0 alone for the base), (T,)."""
    terminated: np.ndarray
    """(T,) bool."""
    truncated: np.ndarray
    """(T,) bool."""
    episode: np.ndarray
    """(T,) episode index of each step."""
    skipped_episodes: dict[str, int]
    """Episodes left out, by reason."""

    @property
    def num_steps(self) -> int:
        """T."""
        return len(self.reward)

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of each complete episode, in episode order."""
        _, first = np.unique(self.episode, return_index=True)
        return np.add.reduceat(self.reward, np.sort(first))


def decoded_messages(paths: Sequence[Union[str, os.PathLike]]):
    """Yield (topic, type name, log time, decoded message) of every message of the bags."""
    decoders: dict[tuple[str, str], Any] = {}
    for path in paths:
        reader = open_bag(path)
        definitions = reader.definitions
        for message in reader.messages():
            decoder = decoders.get((str(path), message.type_name))
            if decoder is None:
                try:
                    decoder = decoder_for(definitions[message.type_name])
                except DefinitionError as exc:
                    raise TransitionError(f'{path}: topic {message.topic}: {exc}') from None
                decoders[(str(path), message.type_name)] = decoder
            yield message.topic, message.type_name, message.log_time_ns, decoder(message.data)


def load_transitions(paths: Sequence[Union[str, os.PathLike]], task: str, instance: str,
                     module: Optional[str] = None) -> Transitions:
    """
    Rebuild the transitions of the module serving ``instance`` of ``task`` from bags.

    ``module`` picks the acting module by name when several served the instance (a swap);
    by default every Action for the instance counts. Raises :class:`TransitionError` when
    nothing usable is in the bags, naming why.
    """
    spec = TaskSpec.parse(task)
    if instance not in spec.instances:
        raise TransitionError(f'instance {instance!r} is not in task {task} ({spec.instances})')
    robots: dict[Key, object] = {}
    attrs: dict[str, dict[Key, object]] = {inst: {} for inst in spec.instances[1:]}
    acted: dict[Key, object] = {}
    upstream: dict[Key, object] = {}
    rewards: dict[Key, object] = {}
    depth = spec.instances.index(instance)
    for _topic, type_name, _t, msg in decoded_messages(paths):
        if type_name == ROBOT_STATE.message:
            robots[(msg.episode, msg.step)] = msg
        elif type_name in KIND_OF_MESSAGE:
            if msg.instance in attrs:
                attrs[msg.instance][(msg.episode, msg.step)] = msg
        elif type_name == 'can_msgs/msg/Action':
            served = msg.instance or BASE
            if served == instance and msg.depth == depth and (module is None
                                                              or msg.module == module):
                acted[(msg.episode, msg.step)] = msg
            elif msg.depth == depth - 1:
                upstream[(msg.episode, msg.step)] = msg
        elif type_name == 'can_msgs/msg/StepReward':
            rewards[(msg.episode, msg.step)] = msg
    if not acted:
        raise TransitionError(f'no Action of a module serving {instance!r} at depth {depth} '
                              f'in {[str(p) for p in paths]}')
    return _assemble(spec, instance, robots, attrs, acted, upstream, rewards)


def _observations(spec: TaskSpec, robot_msg, attrs, key: Key) -> Optional[dict[str, np.ndarray]]:
    obs = {BASE: observation_from_messages(BASE, robot_msg)}
    for inst in spec.instances[1:]:
        msg = attrs[inst].get(key)
        if msg is None:
            return None
        obs[inst] = observation_from_messages(spec.kind_of(inst), robot_msg, msg)
    return obs


def _assemble(spec, instance, robots, attrs, acted, upstream, rewards) -> Transitions:
    skipped: dict[str, int] = {}
    rows: list[_Row] = []
    episodes = sorted({key[0] for key in acted})
    for episode in episodes:
        steps = sorted(k for e, k in rewards if e == episode)
        ended = [k for k in steps if rewards[(episode, k)].terminated
                 or rewards[(episode, k)].truncated]
        reason = ''
        if not steps or not ended or steps != list(range(ended[0] + 1)):
            reason = 'incomplete'
        elif any(rewards[(episode, k)].fallback for k in steps):
            reason = 'fallback'
        episode_rows = []
        for k in steps if not reason else []:
            key, next_key = (episode, k), (episode, k + 1)
            action = acted.get(key)
            if action is None or key not in robots or next_key not in robots:
                reason = 'incomplete'
                break
            if not action.sampled:
                reason = 'not sampled'
                break
            up = upstream.get(key)
            if instance != BASE and up is None:
                reason = 'incomplete'
                break
            obs = _observations(spec, robots[key], attrs, key)
            next_obs = _observations(spec, robots[next_key], attrs, next_key)
            if obs is None or next_obs is None:
                reason = 'incomplete'
                break
            reward_msg = rewards[key]
            terms = list(reward_msg.terms)
            reward = reward_msg.rewards[terms.index(BASE)]
            if instance != BASE:
                reward += reward_msg.rewards[terms.index(instance)]
            output = action.action if instance == BASE else action.compensation
            episode_rows.append(_Row(
                obs=obs, next_obs=next_obs, upstream_action=None if up is None else up.action,
                output=output, log_prob=action.log_prob, reward=reward,
                terminated=reward_msg.terminated, truncated=reward_msg.truncated,
                episode=episode, module=action.module))
        if reason:
            skipped[reason] = skipped.get(reason, 0) + 1
            continue
        rows.extend(episode_rows)
    if not rows:
        raise TransitionError(f'no complete episode of {instance!r} with sampled actions '
                              f'(skipped: {skipped})')
    instances = spec.instances
    return Transitions(
        instance=instance, module=rows[-1].module,
        obs={i: np.array([r.obs[i] for r in rows]) for i in instances},
        next_obs={i: np.array([r.next_obs[i] for r in rows]) for i in instances},
        upstream_action=None if instance == BASE else np.array(
            [r.upstream_action for r in rows], float),
        output=np.array([r.output for r in rows], float),
        log_prob=np.array([r.log_prob for r in rows]),
        reward=np.array([r.reward for r in rows]),
        terminated=np.array([r.terminated for r in rows], bool),
        truncated=np.array([r.truncated for r in rows], bool),
        episode=np.array([r.episode for r in rows]), skipped_episodes=skipped)
