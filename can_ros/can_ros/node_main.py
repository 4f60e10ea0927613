"""
What the CAN stack's long-running nodes share: the control-loop QoS and the Jazzy ``main()``.

``run_node`` is the ros2/demos (jazzy) idiom, once: ``rclpy.init(args=args)``, build the node,
spin inside ``try``, treat Ctrl-C and an external shutdown as a clean exit, print a bad
parameter as one line with exit code 2, and in ``finally`` print the node's counters, destroy it
and ``rclpy.try_shutdown()``.
"""

import contextlib
import ctypes
import functools
import gc
import os
import signal
import sys
import threading
import time
from typing import Callable, Optional, Sequence

from can_ros import realtime
from can_ros.dds_profile import use_control_profile
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

ACTION_DRAIN_S = 0.005
"""How long an action subscription keeps taking queued messages per delivery, s."""


CONTROL_DEPTH = 1000
"""History depth of the control-loop publishers (see :func:`control_qos`)."""


def control_qos() -> QoSProfile:
    """
    Return the QoS of every control-loop topic: reliable, keep last ``CONTROL_DEPTH`` (1000).

    The depth is what a reliable subscriber that is held up gets resent: the writer keeps the
    last 1000 messages until every reader acknowledged them. A lockstep graph takes hundreds
    of steps a second, and with keep-last 10 a recorder whose process was held up for 40
    steps on a busy machine lost 28 steps of every topic (the demo's bag; its replay then
    ran out of actions). With 1000 it loses nothing up to a hold-up of 1000 steps (5 s at
    200 Hz); the recorder counts what is lost beyond. Subscribers choose their own depth
    (modules keep 10), and a keep-last writer never blocks; a lockstep sim_node holds its
    next step instead once a reliable subscriber may be ``max_backlog_steps`` (800) steps
    behind (can_sim.ros.sim_node, ``SimNode.held_back``), so a stopped recorder stops the
    graph rather than lose steps. Cost: 0.3 MiB more in a process with seven such publishers.
    """
    return QoSProfile(depth=CONTROL_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def action_qos() -> QoSProfile:
    """
    Return the QoS of a subscription to an action topic: reliable, keep all.

    Anyone on the domain can publish on an action topic. With keep-last 10 a flood of bad
    messages pushed the valid action of a step out of the queue before it was read, and the
    pushed-out messages were never counted (issue 14). Keep-all loses nothing on the reader's
    side: every message is read, judged and counted (the node drains the queue, see
    ``SwitchableSubscription(drain=...)``); when a flood outruns the reader, the reliable
    protocol pushes back on the writers instead of dropping (publishers here are keep-last,
    so they never block). Offered QoS is unchanged: keep-all readers match keep-last writers.
    """
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE)


def events_executor(node: Node) -> Executor:
    """
    Return rclpy's C++ EventsExecutor (a drop-in for SingleThreadedExecutor) with ``node``.

    A flood of bad messages wakes a node once per message. Python's SingleThreadedExecutor
    rebuilds its wait set at every wake (~100 us here, and rclpy.spin_once(node) also adds and
    removes the node each call): a 2.5 kHz flood took half a core from sim_node. The events
    executor takes each message from a queue filled by the middleware's callbacks: 15 to 20 %
    of a core for the same flood (issue 14, can_bringup/benchmarks/bench_flood.py).
    """
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    return executor


def spin_events(node: Node) -> None:
    """
    Spin ``node`` on :func:`events_executor` until the context shuts down.

    In timed turns: the events executor's own ``spin()`` took no message and ignored Ctrl-C
    here (rclpy 7.1.6).
    """
    executor = events_executor(node)
    while rclpy.ok(context=node.context):
        executor.spin_once(timeout_sec=0.1)


def quiet_after_shutdown(callback: Callable) -> Callable:
    """
    Wrap a node's callback: an error it raises once the node's context has shut down is dropped.

    Ctrl-C shuts the context down from rclpy's signal thread, under a callback that may be
    publishing: ``publish`` then fails with "publisher's context is invalid", which the events
    executor prints as a FATAL with a traceback although the node is stopping as asked. An
    error while the context is up is raised as before.
    """
    @functools.wraps(callback)
    def wrapper(self: Node, *args: object) -> object:
        try:
            return callback(self, *args)
        except Exception:
            if self.context.ok():
                raise
            return None
    return wrapper


def _ctrl_c(signum: int, frame: object) -> None:
    """SIGINT, after rclpy's own handler shut the context down: no KeyboardInterrupt."""


def freeze_heap() -> None:
    """
    Collect once and move every object alive now out of the garbage collector's reach.

    For a node about to spin: what it built (modules, the MuJoCo model, rclpy's entities)
    lives as long as the process, yet every generation-1 and -2 collection walked it again:
    about 1 ms a pass, 66 passes in 20 s across the 7 processes of a 5-module chain at
    200 Hz, each one on the chain's path when it hit a module. Frozen, a pass walks only
    what the callbacks made since (``gc.freeze``, Python 3.7+).
    """
    gc.collect()
    gc.freeze()


def shutting_down(timeout: float) -> bool:
    """Return whether the default context shuts down within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def missing_params_files(args: Optional[Sequence[str]]) -> list[str]:
    """Return the ``--params-file`` paths among ROS arguments that name no readable file."""
    args = list(sys.argv if args is None else args)
    missing = []
    for flag, path in zip(args, args[1:]):
        if flag == '--params-file' and not os.access(path, os.R_OK):
            missing.append(path)
    return missing


def init_ros(name: str, args: Optional[Sequence[str]] = None) -> None:
    """
    ``rclpy.init(args=args)``; first, a missing ``--params-file`` is one line and exit 2.

    rcl would fail with ``RCLError: failed to initialize rcl: Couldn't parse params file``
    and a traceback; a relative path is relative to the directory the command runs in.
    Before init, the scheduling asked for by ``CAN_SCHED_FIFO`` and ``CAN_CPUS`` is applied
    (:mod:`can_ros.realtime`), so that the middleware's threads inherit it; a bad value is one
    line and exit 2, a refusal by the kernel one warning. Ctrl-C shuts the context down and
    raises nothing (the spin loops end on ``rclpy.ok()``). Fast DDS runs with the stack's
    profile (:mod:`can_ros.dds_profile`: lost samples repaired within 50 ms).
    """
    for path in missing_params_files(args):
        where = '' if os.path.isabs(path) else f' (relative to {os.getcwd()})'
        print(f'{name}: --params-file {path}: no such file{where}', file=sys.stderr)
        raise SystemExit(2)
    try:
        scheduling = realtime.from_environment()
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        raise SystemExit(2) from None
    for line in realtime.apply(scheduling):
        print(f'{name}: warning: {line}', file=sys.stderr, flush=True)
    if threading.current_thread() is threading.main_thread():
        # rclpy's SIGINT handler, installed by init, shuts the context down and then calls the
        # handler it found: Python's would raise KeyboardInterrupt wherever the main thread is,
        # inside a callback too (the events executor printed it as a FATAL with a traceback,
        # at 200 Hz in 2 of 2 runs of 8 Ctrl-C). The spin loops stop on rclpy.ok() instead.
        signal.signal(signal.SIGINT, _ctrl_c)
    use_control_profile()
    rclpy.init(args=args)


def run_node(make_node: Callable[[], Node], name: str, spin: Callable[[Node], None],
             args: list[str] | None = None) -> int:
    """
    Run ``make_node()`` with ``spin(node)``; return the process exit code.

    0 on a normal end, Ctrl-C or an external shutdown; 2 when the node refuses its parameters
    (a ValueError, printed as ``name: reason``). The node's ``summary()`` line is printed on
    stderr when it stops; a teardown that hangs ends the process after ``TEARDOWN_S``
    (:func:`teardown_watchdog`).
    """
    init_ros(name, args)
    node = None
    code = 1  # an error that propagates
    try:
        node = make_node()
        freeze_heap()
        spin(node)
        code = 0
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        code = 2
    except Exception:
        # A take or callback that ran while SIGINT/SIGTERM shut the context down fails with
        # whatever rclpy raises then; rclpy.ok() turns False a moment later (seen in CI: a
        # pybind11 RuntimeError from take_message). An error while running keeps it True.
        if not shutting_down(timeout=1.0):
            raise
        code = 0
    finally:
        if node is not None:
            print(f'{name}: {node.summary()}', file=sys.stderr, flush=True)
        with teardown_watchdog(name, code):
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


TEARDOWN_S = 5.0
"""Longest a node's teardown (destroy_node, then rclpy's shutdown) may take, s."""


NATIVE_MARGIN_S = 1.0
"""How much later than the Python timer the native one ends the process, s."""


@contextlib.contextmanager
def teardown_watchdog(name: str, code: int, limit: Optional[float] = None):
    """
    Run the block; past ``limit`` s (``TEARDOWN_S``) say so and end the process with ``code``.

    Seen once in a loaded test run: an attribute node that had printed its summary on Ctrl-C
    did not exit, not even on SIGTERM (held inside the middleware's teardown, where Python's
    signal handlers do not run), and was killed. What the node owned is done by then (it has
    no file open; the recorder comes here once its bag is closed), so ending the process loses
    nothing.

    Two timers: a Python one that prints the reason and exits, and NATIVE_MARGIN_S later a
    native one (:func:`native_exit_timer`) for a teardown that holds the interpreter lock,
    where no Python thread runs: in CI a node held so outlived the 5 s Python timer by 35 s and
    was killed. That one exits without a word; the summary line is printed before either.
    """
    limit = TEARDOWN_S if limit is None else limit

    def expire() -> None:
        print(f'{name}: shutting down took over {limit:g} s (held in the middleware); '
              f'exiting with {code}', file=sys.stderr, flush=True)
        os._exit(code)

    timer = threading.Timer(limit, expire)
    timer.daemon = True
    timer.start()
    native = native_exit_timer(limit + NATIVE_MARGIN_S, code)
    try:
        yield
    finally:
        timer.cancel()
        if native is not None:
            native()


class _SigEvent(ctypes.Structure):
    """Linux's ``struct sigevent`` (64 bytes) with the SIGEV_THREAD members."""

    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('function', ctypes.c_void_p), ('attribute', ctypes.c_void_p),
                ('pad', ctypes.c_int * 8)]


class _ITimerSpec(ctypes.Structure):
    """``struct itimerspec``: interval, then first expiry, each (seconds, nanoseconds)."""

    _fields_ = [('interval_s', ctypes.c_long), ('interval_ns', ctypes.c_long),
                ('value_s', ctypes.c_long), ('value_ns', ctypes.c_long)]


def native_exit_timer(seconds: float, code: int) -> Optional[Callable[[], None]]:
    """
    Arm a POSIX timer that calls ``_exit(code)`` after ``seconds``; return its disarm function.

    ``timer_create`` with SIGEV_THREAD: at expiry the C library starts a thread that calls the
    given function with the given value, with no Python in between, so it runs while another
    thread holds the interpreter lock. None where that is not available (not Linux).
    """
    if not sys.platform.startswith('linux'):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
    except (OSError, AttributeError):  # glibc before 2.34 keeps timers in librt
        try:
            librt = ctypes.CDLL('librt.so.1', use_errno=True)
            libc = ctypes.CDLL(None)
            create, settime, delete = librt.timer_create, librt.timer_settime, librt.timer_delete
        except (OSError, AttributeError):
            return None
    sigev_thread, clock_monotonic = 2, 1
    event = _SigEvent(value=code, notify=sigev_thread,
                      function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if create(clock_monotonic, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return None
    whole = int(seconds)
    spec = _ITimerSpec(0, 0, whole, int((seconds - whole) * 1e9))
    if settime(timer, 0, ctypes.byref(spec), None) != 0:
        delete(timer)
        return None
    return lambda: delete(timer)
