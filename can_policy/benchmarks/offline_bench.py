"""
Offline trainer speed: bag -> PPO batch with the project's path, against rosbags decoding.

Every figure comes from one run of this script, each measurement in a fresh process (so its
peak RSS is its own), the machine load beside them::

    python can_policy/benchmarks/offline_bench.py                  # makes /tmp/can_bench/bag
    python can_policy/benchmarks/offline_bench.py --bag /tmp/b --big /tmp/bags_big

Measured, on the same bag:

* ``rosbags``: ``rosbags.rosbag2.Reader`` and ``Typestore.deserialize_cdr`` of every message
  (types registered from the bag's own schemas): the decoding throughput to meet;
* ``mcap_ros2`` (with ``--mcap-ros2``): ``mcap`` reader + ``mcap_ros2`` decoder, every message;
* ``project``: :func:`can_policy.offline.bag_transitions.iter_transitions` and the actor and
  critic input arrays of the PPO batch (what ``train_from_bags`` computes before its update);
* ``train_from_bags``: the whole command, PPO update included (with ``--train``).

Times run from after the imports and set-up (loading the checkpoint) to the last item; the
peak RSS is the whole process's (torch alone is ~300 MB of it). Throughputs are
transitions/s, where the transitions are those the project path finds in the
bag (the decoders' time is turned into the same unit). ``--big`` adds the project path on a
large bag (streamed, ``batch_steps`` transitions at a time) for its peak RSS.
"""

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
TASK = 'point_mass:reach+obstacle'
INSTANCE = 'obstacle_0'


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f'load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs'


class _Clock:
    """Wall and CPU time from start() (after the imports and the set-up) to the end."""

    def start(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()


CLOCK = _Clock()


def _measure_rosbags(bag: str) -> int:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, get_types_from_msg, Stores
    CLOCK.start()
    store = get_typestore(Stores.EMPTY)
    count = 0
    with Reader(bag) as reader:
        types = {}
        for connection in reader.connections:
            types.update(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        store.register(types)
        for connection, _, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            count += 1
    return count


def _measure_mcap_ros2(bag: str) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    CLOCK.start()
    count = 0
    for path in sorted(pathlib.Path(bag).glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages():
                count += 1
    return count


def _measure_project(bag: str, batch_steps: int) -> int:
    from can_policy.model.modules import load_module
    from can_policy.model.shipped import resolve_module
    from can_policy.offline.bag_train import _inputs
    from can_policy.offline.bag_transitions import iter_transitions
    from can_policy.model import checkpoint as ckpt
    from can_sim.env import make_env
    import torch
    env = make_env(TASK, 1)
    module = load_module(str(resolve_module('point_mass_obstacle')),
                         ckpt.slot_from_env(env, INSTANCE))
    instances = env.instances
    count = 0
    CLOCK.start()
    for transitions in iter_transitions([bag], TASK, INSTANCE, batch_steps=batch_steps,
                                        on_warning=lambda text: None):
        actor, critic, next_critic = _inputs(transitions, instances, INSTANCE, module)
        torch.from_numpy(actor).float(), torch.from_numpy(critic).float()
        count += transitions.num_steps
    return count


def _measure_train(bag: str, out: str) -> int:
    from can_policy.model.shipped import resolve_module
    from can_policy.offline.bag_train import train_from_bags
    from can_policy.rl.config import TrainConfig
    base = resolve_module('point_mass_base')
    config = TrainConfig(task=TASK, instance=INSTANCE, upstream=(f'reach={base}',),
                         progress=False, tensorboard=False, plot=False)
    CLOCK.start()
    return train_from_bags([bag], str(resolve_module('point_mass_obstacle')), out,
                           config).steps


def _child(what: str, bag: str, extra: str) -> None:
    """Run one measurement in this process and print it as JSON."""
    if what == 'rosbags':
        count = _measure_rosbags(bag)
    elif what == 'mcap_ros2':
        count = _measure_mcap_ros2(bag)
    elif what == 'project':
        count = _measure_project(bag, int(extra or 0))
    else:
        count = _measure_train(bag, extra)
    print(json.dumps({'what': what, 'count': count, 'wall_s': time.perf_counter() - CLOCK.wall,
                      'cpu_s': time.process_time() - CLOCK.cpu,
                      'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def _run(what: str, bag: str, extra: str = '') -> dict:
    out = subprocess.run([sys.executable, __file__, '--child', what, '--bag', bag,
                          '--extra', extra], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f'{what} failed: {out.stderr.strip().splitlines()[-1:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def _size_mb(bag: str) -> float:
    return sum(p.stat().st_size for p in pathlib.Path(bag).glob('*.mcap')) / 2**20


def main(argv=None) -> int:
    """Entry point: print the figures side by side."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', default='/tmp/can_bench/bag',
                        help='bag to measure (written by bench_bag.py when missing)')
    parser.add_argument('--transitions', type=int, default=36_000,
                        help='size of the bag written when --bag is missing')
    parser.add_argument('--big', default='', help='a large bag: peak RSS of the project path')
    parser.add_argument('--batch-steps', type=int, default=262_144)
    parser.add_argument('--mcap-ros2', action='store_true', help='measure mcap_ros2 too')
    parser.add_argument('--train', action='store_true', help='measure train_from_bags too')
    parser.add_argument('--child', default='', help=argparse.SUPPRESS)
    parser.add_argument('--extra', default='', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child, args.bag, args.extra)
        return 0
    if not pathlib.Path(args.bag).exists():
        sys.path.insert(0, str(HERE))
        from bench_bag import write_bench_bag
        print(f'writing {args.bag} ({args.transitions} transitions) ...', flush=True)
        write_bench_bag(args.bag, args.transitions)
    print(f'bag {args.bag}: {_size_mb(args.bag):.1f} MB; before: {_load()}', flush=True)
    runs = [_run('rosbags', args.bag)]
    if args.mcap_ros2:
        runs.append(_run('mcap_ros2', args.bag))
    runs.append(_run('project', args.bag, str(args.batch_steps)))
    if args.train:
        runs.append(_run('train_from_bags', args.bag, f'/tmp/can_bench_train_{os.getpid()}'))
    transitions = next(r['count'] for r in runs if r['what'] == 'project')
    print(f'{"path":<16} {"items":>9} {"wall s":>8} {"cpu s":>7} {"trans/s wall":>13} '
          f'{"trans/s cpu":>12} {"peak RSS MB":>12}')
    for r in runs:
        print(f'{r["what"]:<16} {r["count"]:>9} {r["wall_s"]:>8.2f} {r["cpu_s"]:>7.2f} '
              f'{transitions / r["wall_s"]:>13,.0f} {transitions / r["cpu_s"]:>12,.0f} '
              f'{r["peak_rss_mb"]:>12.0f}')
    rosbags = runs[0]
    project = next(r for r in runs if r['what'] == 'project')
    print(f'project / rosbags throughput: {rosbags["wall_s"] / project["wall_s"]:.2f}x wall, '
          f'{rosbags["cpu_s"] / project["cpu_s"]:.2f}x cpu (target >= 1; and >= 25,000 '
          f'transitions/s: {transitions / project["wall_s"]:,.0f} wall, '
          f'{transitions / project["cpu_s"]:,.0f} cpu)')
    if args.big:
        big = _run('project', args.big, str(args.batch_steps))
        print(f'large bag {args.big}: {_size_mb(args.big):.0f} MB, {big["count"]} transitions '
              f'in {big["wall_s"]:.1f} s wall ({big["count"] / big["wall_s"]:,.0f}/s), '
              f'peak RSS {big["peak_rss_mb"]:.0f} MB (batch_steps {args.batch_steps})')
    print(f'after: {_load()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
