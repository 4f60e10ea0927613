"""
What the CAN stack's long-running nodes share: the control-loop QoS and the Jazzy ``main()``.

``run_node`` is the ros2/demos (jazzy) idiom, once: ``rclpy.init(args=args)``, build the node,
spin inside ``try``, treat Ctrl-C and an external shutdown as a clean exit, print a bad
parameter as one line with exit code 2, and in ``finally`` print the node's counters, destroy it
and ``rclpy.try_shutdown()``.
"""

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy


def control_qos() -> QoSProfile:
    """Return the QoS of every control-loop topic: reliable, keep last 10."""
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def run_node(make_node: Callable[[], Node], name: str, spin: Callable[[Node], None],
             args: list[str] | None = None) -> int:
    """
    Run ``make_node()`` with ``spin(node)``; return the process exit code.

    0 on a normal end, Ctrl-C or an external shutdown; 2 when the node refuses its parameters
    (a ValueError, printed as ``name: reason``). The node's ``summary()`` line is printed on
    stderr when it stops.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        spin(node)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        return 2
    except Exception:
        if rclpy.ok():
            raise
        return 0  # a callback that ran while SIGINT/SIGTERM shut the context down
    finally:
        if node is not None:
            print(f'{name}: {node.summary()}', file=sys.stderr, flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
