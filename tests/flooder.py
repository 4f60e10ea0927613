"""
A separate process that floods one Action topic with bad messages at a fixed rate.

Used by tests/flood_scenario.py (and through it by can_bringup/benchmarks/bench_flood.py)::

    python tests/flooder.py --topic /flood/action --state /flood/state/robot \
        --kind wrong_step --rate 2500 --duration 10

Kinds: ``wrong_step`` (the current episode, a step 1000 to 1999 ahead of the current one),
``nan`` (the current step, NaN values), ``wrong_size`` (the current step, three values), and
``mixed`` (the three in turn). The current (episode, step) comes from the robot state topic,
so NaN and wrong-size messages land on the step in progress. The writer keeps every message
(reliable, keep all): what it counts as sent is what reaches the subscriber's queue, unless
that queue drops it (a publish that the full reader blocks for too long fails and is not
counted as sent). It prints ``ready`` once matched, then ``sent=N failed=F elapsed=S``.
"""

import argparse
import math
import sys
import time

from can_msgs.msg import Action, RobotState
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

KINDS = ('wrong_step', 'nan', 'wrong_size')


def bad_action(kind: str, episode: int, step: int, index: int) -> Action:
    """Return the ``index``-th flood message of ``kind`` for the current (episode, step)."""
    if kind == 'mixed':
        kind = KINDS[index % len(KINDS)]
    msg = Action(episode=episode, step=step, module='flooder', weight=1.0,
                 stamp_ns=time.time_ns(), action=[0.1, -0.1])
    if kind == 'wrong_step':
        msg.step = step + 1000 + index % 1000
    elif kind == 'nan':
        msg.action = [math.nan, 0.0]
    elif kind == 'wrong_size':
        msg.action = [0.1, 0.2, 0.3]
    else:
        raise ValueError(f'unknown flood kind {kind!r}')
    return msg


def main() -> int:
    """Flood until ``--duration`` s pass; print what was sent."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--topic', required=True)
    parser.add_argument('--state', required=True, help='robot state topic (current step)')
    parser.add_argument('--kind', default='wrong_step', choices=(*KINDS, 'mixed'))
    parser.add_argument('--rate', type=float, default=2500.0, help='messages per second')
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--match-timeout', type=float, default=60.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('flooder')
    try:
        current = [0, 0]

        def on_state(msg: RobotState) -> None:
            if not msg.final:
                current[:] = [msg.episode, msg.step]

        node.create_subscription(RobotState, args.state, on_state, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        pub = node.create_publisher(Action, args.topic, QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
        deadline = time.monotonic() + args.match_timeout
        while pub.get_subscription_count() == 0 or current == [0, 0]:
            if time.monotonic() > deadline:
                print('flooder: no subscriber or no state', file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        # Let the subscriber's side of the match settle before the first message.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print('ready', flush=True)
        sent = failed = 0
        start = time.monotonic()
        while True:
            elapsed = time.monotonic() - start
            if elapsed >= args.duration:
                break
            due = int(elapsed * args.rate) - sent
            for _ in range(min(due, 200)):
                try:
                    pub.publish(bad_action(args.kind, current[0], current[1], sent))
                except RuntimeError:  # keep-all writer blocked too long: the reader is full
                    failed += 1
                sent += 1
            rclpy.spin_once(node, timeout_sec=0.0)
            time.sleep(0.0005)
        elapsed = time.monotonic() - start
        # Reliable delivery of the tail before the writer goes away.
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f'sent={sent - failed} failed={failed} elapsed={elapsed:.3f}', flush=True)
        return 0
    except KeyboardInterrupt:
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
