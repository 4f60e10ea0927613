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

Messages are decoded without rclpy, from the ``ros2msg`` schema the bag itself stores, a chunk
at a time into numpy columns (:mod:`can_bag.columns`); the transitions are built from the
columns with numpy joins on (episode, step), never message by message. Memory stays bounded on
a bag of any size: an episode is assembled as soon as its last message is read and its rows
are then dropped, and :func:`iter_transitions` hands the transitions out in batches.
"""

import dataclasses
import os
from typing import Any, Callable, Iterator, Optional, Sequence, Union

from can_bag import BagError, open_bag
from can_bag.columns import iter_columns
from can_bag.upgrade import decoder_for, DefinitionError
from can_sim.interfaces import ATTRIBUTE_STATES, KIND_OF_MESSAGE, ROBOT_STATE
from can_sim.observations import observation_from_records
from can_sim.records import RobotRecord
from can_sim.task import BASE, TaskSpec
import numpy as np

Key = tuple[int, int]
"""(episode, step)."""

STALE_NS = 600 * 10**9
"""An episode with no new message for this long (log time) is given up as incomplete."""
WINDOW_MESSAGES = 200_000
"""Messages read between two assemblies of the episodes completed meanwhile."""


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


_ROBOT_FIELDS = [f.name for f in dataclasses.fields(RobotRecord)]
_ACTION_FIELDS = ('episode', 'step', 'module', 'instance', 'depth', 'action', 'compensation',
                  'sampled', 'log_prob')
_REWARD_FIELDS = ('episode', 'step', 'terms', 'rewards', 'terminated', 'truncated', 'fallback')


def _key(columns: dict) -> np.ndarray:
    """(episode, step) as one int64: episode * 2**32 + step."""
    return (columns['episode'].astype(np.int64) << 32) | columns['step'].astype(np.int64)


class _Table:
    """Rows of one kind of message still waiting for their episode to complete."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.parts: list[dict] = []
        self.data: Optional[dict] = None

    def add(self, columns: dict, time_ns: np.ndarray, rows: Optional[np.ndarray] = None) -> None:
        part = {n: columns[n] for n in self.names}
        part['_time'] = time_ns
        if rows is not None:
            part = {n: c[rows] for n, c in part.items()}
        if len(part['_time']):
            self.parts.append(part)

    def merged(self) -> dict:
        """Return every waiting row as one set of columns (with '_key' and '_time')."""
        parts = ([self.data] if self.data is not None else []) + self.parts
        self.parts = []
        if not parts:
            self.data = None
            return {}
        for part in parts:
            if '_key' not in part:
                part['_key'] = _key(part)
        if len(parts) == 1:
            data = parts[0]
        else:
            data = {n: _concat([p[n] for p in parts]) for n in parts[0]}
        self.data = data
        return data

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the rows where ``mask``."""
        if self.data is not None:
            self.data = {n: c[mask] for n, c in self.data.items()}


def _concat(arrays: list) -> np.ndarray:
    if len({a.shape[1:] for a in arrays}) == 1:
        return np.concatenate(arrays)
    out = np.empty(sum(len(a) for a in arrays), object)
    i = 0
    for a in arrays:
        for row in a:
            out[i] = row
            i += 1
    return out


def _last_index(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique keys and the row of the last occurrence of each (a later message wins)."""
    order = np.argsort(keys, kind='stable')
    sorted_keys = keys[order]
    last = np.ones(len(order), bool)
    last[:-1] = sorted_keys[1:] != sorted_keys[:-1]
    return sorted_keys[last], order[last]


def _lookup(unique: np.ndarray, rows: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Row of each key in a table (-1 where the key is absent)."""
    if not len(unique):
        return np.full(len(keys), -1)
    pos = np.minimum(np.searchsorted(unique, keys), len(unique) - 1)
    return np.where(unique[pos] == keys, rows[pos], -1)


class _Assembler:
    """Builds the transitions of completed episodes from the waiting rows of one bag."""

    def __init__(self, spec: TaskSpec, instance: str, module: Optional[str]) -> None:
        self.spec = spec
        self.instance = instance
        self.module = module
        self.depth = spec.instances.index(instance)
        self.attr_kinds = {inst: spec.kind_of(inst) for inst in spec.instances[1:]}
        self.attr_fields = {
            inst: [f.name for f in dataclasses.fields(ATTRIBUTE_STATES[kind].record)]
            for inst, kind in self.attr_kinds.items()}
        self.skipped: dict[str, int] = {}
        self.acted_any = False
        self.new_bag()

    def new_bag(self) -> None:
        self.robots = _Table(_ROBOT_FIELDS + ['final'])
        self.attrs = {inst: _Table(sorted(set(names) | {'instance'}))
                      for inst, names in self.attr_fields.items()}
        self.acted = _Table(_ACTION_FIELDS)
        self.upstream = _Table(('episode', 'step', 'action'))
        self.rewards = _Table(_REWARD_FIELDS)
        self.done_episodes: set = set()
        self.newest_ns = 0

    def add(self, batch) -> None:
        """File one topic's columns into the waiting rows."""
        c, t = batch.columns, batch.log_time_ns
        if len(t):
            self.newest_ns = max(self.newest_ns, int(t.max()))
        if batch.type_name == ROBOT_STATE.message:
            self.robots.add(c, t)
        elif batch.type_name in KIND_OF_MESSAGE:
            instances = c['instance']
            for inst, table in self.attrs.items():
                rows = np.flatnonzero(instances == inst)
                if len(rows):
                    table.add(c, t, rows)
        elif batch.type_name == 'can_msgs/msg/Action':
            served = np.where(c['instance'] == '', BASE, c['instance'])
            depth = c['depth'].astype(np.int64)
            mine = (served == self.instance) & (depth == self.depth)
            if self.module is not None:
                mine &= c['module'] == self.module
            up = ~mine & (depth == self.depth - 1)
            if mine.any():
                self.acted_any = True
                self.acted.add(c, t, np.flatnonzero(mine))
            if up.any():
                self.upstream.add(c, t, np.flatnonzero(up))
        elif batch.type_name == 'can_msgs/msg/StepReward':
            self.rewards.add(c, t)

    def _skip(self, reason: str, count: int) -> None:
        if count:
            self.skipped[reason] = self.skipped.get(reason, 0) + int(count)

    def assemble(self, final: bool) -> Optional[dict]:
        """Assemble every episode that is complete (with ``final``: every episode left)."""
        rewards = self.rewards.merged()
        robots = self.robots.merged()
        attrs = {inst: table.merged() for inst, table in self.attrs.items()}
        acted = self.acted.merged()
        upstream = self.upstream.merged()
        if not rewards or not acted:
            if final:
                self._finish_orphans(acted)
            return None
        r_unique, r_rows = _last_index(rewards['_key'])
        robot_unique, robot_rows = _last_index(robots['_key']) if robots else (
            np.zeros(0, np.int64), np.zeros(0, np.int64))
        attr_index = {inst: _last_index(a['_key']) if a else (np.zeros(0, np.int64),) * 2
                      for inst, a in attrs.items()}
        a_unique, a_rows = _last_index(acted['_key'])
        up_unique, up_rows = _last_index(upstream['_key']) if upstream else (
            np.zeros(0, np.int64),) * 2
        episode_of = r_unique >> 32
        step_of = r_unique & 0xFFFFFFFF
        ended = rewards['terminated'][r_rows] | rewards['truncated'][r_rows]
        # The first ended step of each episode, and whether its final states are here.
        episodes, first_row, counts = np.unique(episode_of, return_index=True,
                                                return_counts=True)
        big = np.iinfo(np.int64).max
        end_step = np.full(len(episodes), big)
        np.minimum.at(end_step, np.searchsorted(episodes, episode_of[ended]), step_of[ended])
        has_end = end_step != big
        next_key = (episodes << 32) | np.where(has_end, end_step + 1, 0)
        complete = has_end & (_lookup(robot_unique, robot_rows, next_key) >= 0)
        for unique, rows in attr_index.values():
            complete &= _lookup(unique, rows, next_key) >= 0
        last_time = np.maximum.reduceat(rewards['_time'][r_rows], first_row) if len(
            first_row) else np.zeros(0)
        stale = last_time < self.newest_ns - STALE_NS
        take = complete | stale | final
        acted_episodes = np.unique(acted['_key'] >> 32)
        take_ep = episodes[take]
        out = None
        if take.any():
            out = self._build(take_ep, complete[take], end_step[take], counts[take],
                              rewards, r_unique, r_rows, robots, robot_unique, robot_rows,
                              attrs, attr_index, acted, a_unique, a_rows, upstream, up_unique,
                              up_rows, acted_episodes)
        self.done_episodes.update(take_ep.tolist())
        done = np.array(sorted(self.done_episodes), np.int64)
        for table in [self.rewards, self.robots, self.acted, self.upstream,
                      *self.attrs.values()]:
            if table.data is not None:
                table.keep(~np.isin(table.data['_key'] >> 32, done))
        if final:
            self._finish_orphans(self.acted.merged())
        return out

    def _finish_orphans(self, acted: dict) -> None:
        """Episodes the module acted in that never got a reward: incomplete."""
        if acted:
            orphans = set((acted['_key'] >> 32).tolist()) - self.done_episodes
            self._skip('incomplete', len(orphans))
            self.done_episodes.update(orphans)

    def _build(self, episodes, complete, end_step, counts, rewards, r_unique, r_rows, robots,
               robot_unique, robot_rows, attrs, attr_index, acted, a_unique, a_rows, upstream,
               up_unique, up_rows, acted_episodes) -> Optional[dict]:
        # Only episodes the module acted in count (kept or skipped), as before.
        mine = np.isin(episodes, acted_episodes)
        episodes, complete, end_step, counts = (episodes[mine], complete[mine], end_step[mine],
                                                counts[mine])
        # Reward steps must be exactly 0..end.
        ok = complete & (counts == end_step + 1)
        self._skip('incomplete', (~ok).sum())
        episodes, end_step = episodes[ok], end_step[ok]
        if not len(episodes):
            return None
        lengths = end_step + 1
        ep_rows = np.repeat(episodes, lengths)
        starts = np.cumsum(lengths) - lengths
        steps = np.arange(lengths.sum()) - np.repeat(starts, lengths)
        keys = (ep_rows << 32) | steps
        r = _lookup(r_unique, r_rows, keys)
        row_bad = r < 0
        a = _lookup(a_unique, a_rows, keys)
        rb = _lookup(robot_unique, robot_rows, keys)
        rn = _lookup(robot_unique, robot_rows, keys + 1)
        row_bad |= (a < 0) | (rb < 0) | (rn < 0)
        at = {}
        for inst, (unique, rows) in attr_index.items():
            at[inst] = (_lookup(unique, rows, keys), _lookup(unique, rows, keys + 1))
            row_bad |= (at[inst][0] < 0) | (at[inst][1] < 0)
        up = None
        if self.instance != BASE:
            up = _lookup(up_unique, up_rows, keys)
            row_bad |= up < 0
        fallback = np.zeros(len(keys), bool)
        fallback[r >= 0] = rewards['fallback'][r[r >= 0]]
        unsampled = np.zeros(len(keys), bool)
        unsampled[a >= 0] = ~acted['sampled'][a[a >= 0]]
        per_episode = np.repeat(np.arange(len(episodes)), lengths)
        ep_fallback = np.bincount(per_episode, fallback, len(episodes)) > 0
        ep_bad = np.bincount(per_episode, row_bad, len(episodes)) > 0
        ep_unsampled = np.bincount(per_episode, unsampled, len(episodes)) > 0
        self._skip('fallback', ep_fallback.sum())
        self._skip('incomplete', (~ep_fallback & ep_bad).sum())
        self._skip('not sampled', (~ep_fallback & ~ep_bad & ep_unsampled).sum())
        keep_ep = ~(ep_fallback | ep_bad | ep_unsampled)
        if not keep_ep.any():
            return None
        keep = keep_ep[per_episode]
        r, a, rb, rn, ep_rows = r[keep], a[keep], rb[keep], rn[keep], ep_rows[keep]
        robot_now = _robot_record(robots, rb)
        robot_next = _robot_record(robots, rn)
        obs = {BASE: observation_from_records(BASE, robot_now)}
        next_obs = {BASE: observation_from_records(BASE, robot_next)}
        for inst, kind in self.attr_kinds.items():
            now, nxt = at[inst]
            obs[inst] = observation_from_records(
                kind, robot_now, _attr_record(kind, attrs[inst], now[keep]))
            next_obs[inst] = observation_from_records(
                kind, robot_next, _attr_record(kind, attrs[inst], nxt[keep]))
        terms = rewards['terms'][r]
        values = rewards['rewards'][r]
        reward = _term(terms, values, BASE)
        if self.instance != BASE:
            reward = reward + _term(terms, values, self.instance)
        output = acted['action'][a] if self.instance == BASE else acted['compensation'][a]
        return {
            'obs': obs, 'next_obs': next_obs,
            'upstream_action': None if up is None else np.asarray(
                upstream['action'][up[keep]], float),
            'output': np.asarray(output, float), 'log_prob': acted['log_prob'][a].astype(float),
            'reward': reward, 'terminated': rewards['terminated'][r].astype(bool),
            'truncated': rewards['truncated'][r].astype(bool),
            'episode': ep_rows, 'module': str(acted['module'][a[-1]]),
        }


def _term(terms: np.ndarray, values: np.ndarray, name: str) -> np.ndarray:
    """Return the reward of term ``name`` on each row (terms can differ from row to row)."""
    if terms.ndim == 2 and values.ndim == 2:
        hit = terms == name
        if not hit.any(axis=1).all():
            raise TransitionError(f'a StepReward has no {name!r} term')
        return values[np.arange(len(values)), hit.argmax(axis=1)].astype(float)
    out = np.empty(len(terms))
    for i, (t, v) in enumerate(zip(terms, values)):
        out[i] = v[list(t).index(name)]
    return out


def _robot_record(robots: dict, rows: np.ndarray) -> RobotRecord:
    return _record(RobotRecord, robots, rows)


def _attr_record(kind: str, table: dict, rows: np.ndarray):
    return _record(ATTRIBUTE_STATES[kind].record, table, rows)


_DTYPES = {'episode': np.int64, 'step': np.int64, 'joint_index': np.int64,
           'in_contact': bool, 'open': bool}


def _record(record_type, table: dict, rows: np.ndarray):
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(record_type):
        column = table[f.name]
        if f.metadata.get('shared'):
            value = column[rows[0]] if len(rows) else column[0]
            kwargs[f.name] = tuple(value) if isinstance(value, (list, tuple, np.ndarray)) \
                else str(value)
        elif column.dtype == object and column.ndim == 1 and len(column) and isinstance(
                column[0], str):
            kwargs[f.name] = tuple(column[rows])
        else:
            kwargs[f.name] = np.asarray(column[rows], dtype=_DTYPES.get(f.name, np.float64))
    return record_type(**kwargs)


def _transitions(parts: list[dict], instance: str, instances: Sequence[str],
                 skipped: dict[str, int]) -> Transitions:
    return Transitions(
        instance=instance, module=parts[-1]['module'],
        obs={i: np.concatenate([p['obs'][i] for p in parts]) for i in instances},
        next_obs={i: np.concatenate([p['next_obs'][i] for p in parts]) for i in instances},
        upstream_action=None if parts[0]['upstream_action'] is None else np.concatenate(
            [p['upstream_action'] for p in parts]),
        output=np.concatenate([p['output'] for p in parts]),
        log_prob=np.concatenate([p['log_prob'] for p in parts]),
        reward=np.concatenate([p['reward'] for p in parts]),
        terminated=np.concatenate([p['terminated'] for p in parts]),
        truncated=np.concatenate([p['truncated'] for p in parts]),
        episode=np.concatenate([p['episode'] for p in parts]), skipped_episodes=dict(skipped))


def bag_paths(paths: Sequence[Union[str, os.PathLike]]) -> list[str]:
    """
    Expand bag arguments into bags.

    A bag directory or .mcap file stays as is; a directory of bags (one bag per subdirectory
    holding .mcap files, e.g. ``bags/loop`` of ``iter_0``, ``iter_1``, ...) becomes its bags in
    name order.
    """
    out: list[str] = []
    for path in paths:
        path = os.fspath(path)
        if os.path.isdir(path) and not any(n.endswith('.mcap') or n == 'metadata.yaml'
                                           for n in os.listdir(path)):
            subs = sorted(os.path.join(path, n) for n in os.listdir(path)
                          if os.path.isdir(os.path.join(path, n)))
            bags = [s for s in subs if any(n.endswith('.mcap') for n in os.listdir(s))]
            if not bags:
                raise TransitionError(f'{path}: no bag in this directory (no .mcap file in it '
                                      'or in its subdirectories)')
            out.extend(bags)
        else:
            out.append(path)
    return out


def iter_transitions(paths: Sequence[Union[str, os.PathLike]], task: str, instance: str,
                     module: Optional[str] = None, batch_steps: int = 0,
                     on_warning: Optional[Callable[[str], None]] = None
                     ) -> Iterator[Transitions]:
    """
    Yield the transitions of the bags in batches of whole episodes, read a chunk at a time.

    A batch holds at least ``batch_steps`` transitions (the last one what is left); 0: one
    batch of everything. ``skipped_episodes`` of each batch counts the episodes left out so far.
    Damaged chunks and cut files are read around, with one line each to ``on_warning``
    (default: a warning). Raises :class:`TransitionError` when the bags hold nothing usable.
    """
    spec = TaskSpec.parse(task)
    if instance not in spec.instances:
        raise TransitionError(f'instance {instance!r} is not in task {task} ({spec.instances})')
    paths = bag_paths(paths)
    assembler = _Assembler(spec, instance, module)
    pending: list[dict] = []
    pending_steps = 0
    yielded = False
    current_bag = 0
    read = 0
    try:
        stream = iter_columns(paths, None, on_warning)
        for bag_index, batch in stream:
            if bag_index != current_bag:
                part = assembler.assemble(final=True)
                if part is not None:
                    pending.append(part)
                    pending_steps += len(part['reward'])
                assembler.new_bag()
                current_bag = bag_index
            assembler.add(batch)
            read += len(batch)
            if read >= WINDOW_MESSAGES:
                read = 0
                part = assembler.assemble(final=False)
                if part is not None:
                    pending.append(part)
                    pending_steps += len(part['reward'])
            if batch_steps and pending_steps >= batch_steps:
                yield _transitions(pending, instance, spec.instances, assembler.skipped)
                yielded = True
                pending, pending_steps = [], 0
        part = assembler.assemble(final=True)
    except BagError as exc:
        raise TransitionError(str(exc)) from None
    if part is not None:
        pending.append(part)
    if pending:
        yield _transitions(pending, instance, spec.instances, assembler.skipped)
        return
    if yielded:
        return
    if not assembler.acted_any:
        raise TransitionError(f'no Action of a module serving {instance!r} at depth '
                              f'{assembler.depth} in {[str(p) for p in paths]}')
    raise TransitionError(f'no complete episode of {instance!r} with sampled actions '
                          f'(skipped: {assembler.skipped})')


def load_transitions(paths: Sequence[Union[str, os.PathLike]], task: str, instance: str,
                     module: Optional[str] = None,
                     on_warning: Optional[Callable[[str], None]] = None) -> Transitions:
    """
    Rebuild the transitions of the module serving ``instance`` of ``task`` from bags.

    ``module`` picks the acting module by name when several served the instance (a swap);
    by default every Action for the instance counts. Raises :class:`TransitionError` when
    nothing usable is in the bags, naming why. All in memory: for a bag larger than memory use
    :func:`iter_transitions`.
    """
    return next(iter_transitions(paths, task, instance, module, 0, on_warning))
