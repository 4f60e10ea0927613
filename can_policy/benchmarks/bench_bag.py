"""
Write a bag of a cascade run as the live graph records it, fast enough for benchmarks.

``sim_node``, the attribute modules and the recorder are replaced by their in-process cores:
the batched simulator (:func:`can_sim.make_env`), the numpy modules (the shipped checkpoints,
the trained one sampling, as ``explore:=true``) and :class:`can_bag.BagWriter`. Each message is
the can_msgs message the nodes publish, filled the way they fill it (``to_single`` of the
simulator's records, the Action and StepReward fields of attribute_node and sim_node),
serialized by rclpy, and written on the topic the recorder would record it from. ``num_envs``
episodes run side by side, their messages interleaved step by step (several simulators on one
bag, as a larger graph writes), each episode numbered on its own.

    python can_policy/benchmarks/bench_bag.py /tmp/bench_bag --transitions 36000
    python can_policy/benchmarks/bench_bag.py /tmp/big --tile /tmp/bench_bag --size-gb 1

``--tile`` makes a large bag quickly from a small one: its chunks are copied again and again,
each copy's episode numbers and times shifted past the previous copy's (patched in place with
numpy, at the offsets the bag's own schemas give), recompressed and written with their message
indexes and a complete summary, so every reader opens it.
"""

import argparse
import pathlib
import struct
import sys
import time
from typing import Optional
import zlib

from can_bag import BagWriter, TopicMetadata, WriterOptions
from can_msgs.msg import (Action, DoorState, ForceDisturbanceState, ObstacleState, RobotState,
                          SpeedLimitState, StepReward)
from can_policy.model.inference import load_numpy_module
from can_policy.model.shipped import resolve_module
from can_sim.env import make_env
import numpy as np
from rclpy.serialization import serialize_message

STATE_MESSAGES = {'obstacle': ObstacleState, 'door': DoorState,
                  'speed_limit': SpeedLimitState, 'force': ForceDisturbanceState}
NAMESPACE = '/can'
CONTROL_PERIOD_NS = 20_000_000
"""50 Hz, the realtime rate: log times advance by this per step of the batch."""


def _typename(cls) -> str:
    module = cls.__module__.split('.')[0]
    return f'{module}/msg/{cls.__name__}'


def write_bench_bag(out: str, transitions: int, task: str = 'point_mass:reach+obstacle',
                    modules: tuple[str, ...] = ('point_mass_base', 'point_mass_obstacle'),
                    explore: int = -1, num_envs: int = 16, seed: int = 0,
                    options: Optional[WriterOptions] = None) -> dict:
    """
    Write bag ``out`` holding at least ``transitions`` steps of ``task``; return its counts.

    ``modules`` serve the task's instances in cascade order; the module at index ``explore``
    (default: the last) samples its output and logs its log-probability.
    """
    env = make_env(task, num_envs=num_envs)
    env.reset(seed=seed, random_level=1.0)
    instances = env.instances
    stages = [load_numpy_module(str(resolve_module(name))) for name in modules]
    if len(stages) != len(instances):
        raise ValueError(f'{len(modules)} modules for the {len(instances)} instances of {task}')
    explore = explore % len(stages)
    rng = np.random.default_rng(seed)
    writer = BagWriter(out, options or WriterOptions(chunk_size=768 * 1024, flush_interval_s=0))
    robot_topic = f'{NAMESPACE}/state/robot'
    attr_topics = {i: f'{NAMESPACE}/state/{i}' for i in instances[1:]}
    action_topics = [f'{NAMESPACE}/{i}/action' for i in instances[:-1]] + [f'{NAMESPACE}/action']
    reward_topic = f'{NAMESPACE}/reward'
    writer.add_topic(TopicMetadata(robot_topic, _typename(RobotState)))
    for inst, topic in attr_topics.items():
        writer.add_topic(TopicMetadata(topic, _typename(STATE_MESSAGES[env.spec.kind_of(inst)])))
    for topic in action_topics:
        writer.add_topic(TopicMetadata(topic, _typename(Action)))
    writer.add_topic(TopicMetadata(reward_topic, _typename(StepReward)))

    clock = [time.time_ns()]

    def put(topic: str, msg) -> None:
        clock[0] += 1000
        writer.write(topic, serialize_message(msg), clock[0], clock[0] - 200_000)

    episode_ids = np.arange(num_envs)
    next_episode = num_envs
    written = 0

    def publish_states(envs, final: bool) -> None:
        robot = env.robot_record()
        attrs = {i: env.attribute_record(i) for i in instances[1:]}
        for e in envs:
            fields = robot.to_single(e)
            fields['episode'] = int(episode_ids[e])
            put(robot_topic, RobotState(stamp_ns=clock[0], final=final, **fields))
            for inst, rec in attrs.items():
                values = rec.to_single(e)
                values['episode'] = int(episode_ids[e])
                cls = STATE_MESSAGES[env.spec.kind_of(inst)]
                put(attr_topics[inst], cls(stamp_ns=clock[0], **values))

    all_envs = range(num_envs)
    publish_states(all_envs, False)
    while written < transitions:
        obs = env.observe_all()
        outputs = []
        action = None
        for depth, (module, inst) in enumerate(zip(stages, instances)):
            action, comp, weight, log_prob = module.act(
                obs[inst], action, deterministic=depth != explore, rng=rng)
            outputs.append((module, inst, depth, action, comp, weight, log_prob))
        steps = env.step_count.copy()
        result = env.step(action)
        for e in all_envs:
            for module, inst, depth, act, comp, weight, log_prob in outputs:
                put(action_topics[depth], Action(
                    episode=int(episode_ids[e]), step=int(steps[e]), stamp_ns=clock[0],
                    state_stamp_ns=clock[0] - 1000, module=module.spec.name,
                    instance='' if depth == 0 else inst, depth=depth,
                    action=act[e].tolist(), compensation=comp[e].tolist(),
                    weight=float(weight), sampled=depth == explore,
                    log_prob=float(log_prob[e]) if depth == explore else 0.0))
            put(reward_topic, StepReward(
                episode=int(episode_ids[e]), step=int(steps[e]), stamp_ns=clock[0],
                sim_time=float(env.sim_time[e]), terms=list(env.term_names),
                rewards=result.terms[e].tolist(), total=float(result.reward[e]),
                terminated=bool(result.terminated[e]), truncated=bool(result.truncated[e]),
                success=bool(result.success[e]), random_level=float(env.random_level[e]),
                applied_action=result.applied_action[e].tolist(), fallback=False,
                fallback_reason=''))
        written += num_envs
        done = result.terminated | result.truncated
        if done.any():
            publish_states(np.flatnonzero(done), True)
            env.reset_envs(done, 1.0)
            for e in np.flatnonzero(done):
                episode_ids[e] = next_episode
                next_episode += 1
        publish_states(all_envs, False)
        clock[0] += CONTROL_PERIOD_NS
    info = writer.close()
    return {'messages': info.message_count, 'steps': written,
            'bytes': sum(p.stat().st_size for p in pathlib.Path(out).glob('*.mcap'))}


def tile_bag(source: str, out: str, size_bytes: int) -> dict:
    """Write bag ``out``: the chunks of ``source`` repeated (shifted) until ``size_bytes``."""
    from can_bag import write_metadata
    from can_bag.chunks import FileState, read_chunks
    from can_bag.columns import ColumnDecoder
    from can_bag.reader import open_bag
    from can_bag.records import PROFILE
    from mcap.data_stream import RecordBuilder
    from mcap.records import ChunkIndex, DataEnd, Footer, Header, Statistics
    import zstandard
    src_file = sorted(pathlib.Path(source).glob('*.mcap'))[0]
    state = FileState()
    chunks = list(read_chunks(src_file, state))
    episode_at: dict[int, int] = {}
    max_episode, start_ns, end_ns = 0, None, 0
    for chunk in chunks:
        data = np.frombuffer(chunk.buffer, np.uint8)
        for channel_id, (starts, sizes, times, _, _) in chunk.messages.items():
            if channel_id not in episode_at:
                schema = state.schemas[state.channels[channel_id].schema_id]
                decoder = ColumnDecoder(schema.name, schema.data.decode())
                first = np.asarray(starts)[0]
                slots, _ = decoder.layout(data[first:first + np.asarray(sizes)[0]])
                episode_at[channel_id] = next(o for p, _, _, o, _ in slots if p == 'episode')
            rows = np.asarray(starts) + episode_at[channel_id]
            episodes = data[rows[:, None] + np.arange(4)].copy().view('<u4')[:, 0]
            max_episode = max(max_episode, int(episodes.max()))
            start_ns = min(start_ns or times[0], int(np.min(times)))
            end_ns = max(end_ns, int(np.max(times)))
    stride, span = max_episode + 1, end_ns - start_ns + CONTROL_PERIOD_NS
    path = pathlib.Path(out)
    path.mkdir(parents=True)
    name = f'{path.name}_0.mcap'
    compressor = zstandard.ZstdCompressor(level=1)
    indexes, counts = [], {}
    total = 0
    with open(path / name, 'wb') as stream:
        stream.write(b'\x89MCAP0\r\n')
        builder = RecordBuilder()
        Header(profile=PROFILE, library='can_policy bench_bag (tiled)').write(builder)
        stream.write(builder.end())
        copy = 0
        while stream.tell() < size_bytes:
            for chunk in chunks:
                buf = np.frombuffer(chunk.buffer, np.uint8).copy()
                index_records = []
                lo, hi = None, 0
                for channel_id, (starts, sizes, times, _, _) in chunk.messages.items():
                    starts = np.asarray(starts, np.int64)
                    where = starts[:, None] + episode_at[channel_id] + np.arange(4)
                    episodes = buf[where].copy().view('<u4')[:, 0] + copy * stride
                    buf[where] = episodes.view(np.uint8).reshape(-1, 4)
                    new_times = np.asarray(times, np.int64) + copy * span
                    for field in (15, 23):  # log time, publish time in the record head
                        at = starts[:, None] - 31 + field + np.arange(8)
                        old = buf[at].copy().view('<i8')[:, 0]
                        buf[at] = (old + copy * span).view(np.uint8).reshape(-1, 8)
                    pairs = np.empty((len(starts), 2), '<u8')
                    pairs[:, 0], pairs[:, 1] = new_times, starts - 31
                    body = struct.pack('<HI', channel_id, pairs.nbytes) + pairs.tobytes()
                    index_records.append((channel_id, struct.pack('<BQ', 7, len(body)) + body))
                    counts[channel_id] = counts.get(channel_id, 0) + len(starts)
                    lo = int(new_times.min()) if lo is None else min(lo, int(new_times.min()))
                    hi = max(hi, int(new_times.max()))
                    total += len(starts)
                raw = buf.tobytes()
                packed = compressor.compress(raw)
                chunk_offset = stream.tell()
                body = (struct.pack('<QQQI', lo, hi, len(raw), zlib.crc32(raw))
                        + struct.pack('<I', 4) + b'zstd' + struct.pack('<Q', len(packed)) + packed)
                stream.write(struct.pack('<BQ', 6, len(body)) + body)
                index_start = stream.tell()
                offsets = {}
                for channel_id, record in index_records:
                    offsets[channel_id] = stream.tell()
                    stream.write(record)
                indexes.append(ChunkIndex(
                    message_start_time=lo, message_end_time=hi, chunk_start_offset=chunk_offset,
                    chunk_length=9 + len(body), message_index_offsets=offsets,
                    message_index_length=stream.tell() - index_start, compression='zstd',
                    compressed_size=len(packed), uncompressed_size=len(raw)))
            copy += 1
        builder = RecordBuilder()
        DataEnd(data_section_crc=0).write(builder)
        stream.write(builder.end())
        summary_start = stream.tell()
        builder = RecordBuilder()
        for schema in state.schemas.values():
            schema.write(builder)
        for channel in state.channels.values():
            channel.write(builder)
        Statistics(message_count=total, schema_count=len(state.schemas),
                   channel_count=len(state.channels), attachment_count=0, metadata_count=0,
                   chunk_count=len(indexes), message_start_time=start_ns,
                   message_end_time=end_ns + (copy - 1) * span,
                   channel_message_counts=counts).write(builder)
        for index in indexes:
            index.write(builder)
        stream.write(builder.end())
        builder = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0).write(builder)
        stream.write(builder.end())
        stream.write(b'\x89MCAP0\r\n')
    written = open_bag(path).info
    write_metadata(path, written)
    return {'messages': total, 'copies': copy, 'bytes': (path / name).stat().st_size}


def main(argv=None) -> int:
    """Entry point: write a benchmark bag."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('out', help='bag directory to write (must not exist)')
    parser.add_argument('--transitions', type=int, default=36_000)
    parser.add_argument('--num-envs', type=int, default=16)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--tile', default='', help='repeat this bag instead of simulating')
    parser.add_argument('--size-gb', type=float, default=1.0, help='size of a tiled bag')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    if args.tile:
        counts = tile_bag(args.tile, args.out, int(args.size_gb * 2**30))
    else:
        counts = write_bench_bag(args.out, args.transitions, num_envs=args.num_envs,
                                 seed=args.seed)
    print(f'{args.out}: {counts} in {time.perf_counter() - start:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
