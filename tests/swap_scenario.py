"""
Swap modules in a running realtime graph and count the control steps that fell back.

Used by tests/test_swap.py (loose bounds, a loaded CI machine) and by
can_bringup/benchmarks/bench_swap.py (prints the figures). The graph: sim_node in realtime mode,
the base module and an obstacle module, each in its own process; then

1. replace the obstacle module by another (start the new one with the same remappings, wait
   until its first action arrives, then stop the old one: the window measured);
2. insert a door module after it (start it on the obstacle's output, then move sim_node's
   ``action_topic`` parameter to the door's output: the window measured);
3. remove the door module (move ``action_topic`` back, stop the door node);
4. kill the obstacle module with SIGKILL mid-episode, let sim_node fall back, start a
   replacement and check that full control returns.

:func:`run_lifecycle_swaps` measures the managed swap of the README instead: start the
replacement with ``autostart:=false`` and its own ``action_out``, ``configure`` it, then (the
window measured) ``activate`` it, point sim_node's ``action_topic`` at it, wait until sim_node's
/diagnostics show the switch done (``switching from`` empty), ``deactivate`` the old one, and
stop the old process (``shutdown`` first).
"""

import dataclasses
import pathlib
import signal
import subprocess
import time

from can_bringup.graph import cascade, NodeSpec
from can_msgs.msg import Action, StepReward
from can_ros.lifecycle_tools import lifecycle_set
from diagnostic_msgs.msg import DiagnosticArray
from modules_fixture import random_module
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
import rosproc
from scripted import PrivateGraph, QOS

NS = '/swap'
TASK = 'point_mass:reach+obstacle+door'


@dataclasses.dataclass
class SwapReport:
    """Fallback counts per phase of the scenario (at ``rate_hz``)."""

    rate_hz: float
    steady: int = 0
    steady_steps: int = 0
    replace: int = 0
    insert: int = 0
    remove: int = 0
    kill_steps: int = 0
    kill_fallbacks: int = 0
    after_recovery: int = 0
    recovery_steps: int = 0


def _start(node: NodeSpec, workdir: pathlib.Path) -> subprocess.Popen:
    return rosproc.start(node.package, node.executable, *node.ros_args(NS),
                         log=str(workdir / f'{node.name}.log'))


def _module(path, instance, name, action_in, action_out, *params):
    remaps = ['-r', f'action_in:={action_in}'] if action_in else []
    return rosproc.start('can_policy', 'attribute_node', '-r', f'__ns:={NS}',
                         '-r', f'__node:={name}', '-p', f'module:={path}',
                         '-p', f'instance:={instance}', '-r', f'action_out:={action_out}',
                         *remaps, *params, log=str(path.parent / f'{name}.log'))


def _param_set(graph, probe, node, name, value):
    """Set a string parameter through the node's set_parameters service (what param_set does)."""
    client = probe.create_client(SetParameters, f'{node}/set_parameters')
    assert graph.spin_until(client.service_is_ready, timeout=30)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                        string_value=value))]))
    assert graph.spin_until(future.done, timeout=30)
    assert future.result().results[0].successful, future.result().results[0].reason
    probe.destroy_client(client)


def run(workdir: pathlib.Path, rate_hz: float = 50.0, window: float = 1.5) -> SwapReport:
    """Run the scenario; return the fallback counts."""
    report = SwapReport(rate_hz)
    base = random_module(workdir, 'point_mass', 'reach', 1, name='base_a')
    obstacle_a = random_module(workdir, 'point_mass', 'obstacle', 2, name='obstacle_a')
    obstacle_b = random_module(workdir, 'point_mass', 'obstacle', 3, name='obstacle_b')
    door = random_module(workdir, 'point_mass', 'door', 4, name='door_a')
    # The whole chain's wiring comes from the graph description; the scenario starts with the
    # door stage left out (sim_node on obstacle_0's output) and inserts it later.
    layout = cascade(TASK, {'reach': base, 'obstacle_0': obstacle_a, 'door_0': door}, NS,
                     recorder=False, sim={'mode': 'realtime', 'rate_hz': rate_hz,
                                          'min_subscribers': 2, 'episode_steps': 100000})
    obstacle_out = layout.action_topic('obstacle_0')
    door_out = layout.action_topic('door_0')
    procs: dict[str, subprocess.Popen] = {}
    graph = PrivateGraph()
    try:
        probe = graph.add(rclpy.create_node('swap_probe', context=graph.context))
        rewards: list[StepReward] = []
        finals: list[Action] = []
        probe.create_subscription(StepReward, f'{NS}/reward', rewards.append, QOS)
        probe.create_subscription(Action, obstacle_out, finals.append, QOS)
        procs['base'] = _start(layout['base'], workdir)
        procs['obstacle_a'] = _start(layout['obstacle_0'].renamed('obstacle_a'), workdir)
        procs['sim'] = _start(layout['sim_node'].with_remaps(action=obstacle_out), workdir)

        def fallbacks_during(action, settle=window):
            start = len(rewards)
            action()
            graph.spin_until(lambda: False, timeout=settle)
            return sum(r.fallback for r in rewards[start:])

        def steps_and_fallbacks_after(action, steps):
            # Count over the next ``steps`` steps, not seconds: after a SIGKILL, DDS can hold
            # the graph for a moment while it gives up on the dead process.
            start = len(rewards)
            action()
            graph.spin_until(lambda: len(rewards) >= start + steps + 1, timeout=30)
            # The first step may still have had its action in flight.
            window = rewards[start + 1:start + 1 + steps]
            return len(window), sum(r.fallback for r in window)

        assert graph.spin_until(lambda: len(rewards) > rate_hz, timeout=60), _logs(workdir)
        first = len(rewards)
        graph.spin_until(lambda: False, timeout=2.0)
        report.steady = sum(r.fallback for r in rewards[first:])
        report.steady_steps = len(rewards) - first

        # Starting a node is preparation, outside the measured windows: on a 2-core machine a
        # Python process starting up takes a core for a second, whatever the graph does.
        procs['obstacle_b'] = _start(layout['obstacle_0'].renamed('obstacle_b').with_parameters(
            module=str(obstacle_b)), workdir)
        assert graph.spin_until(lambda: any(m.module == 'obstacle_b' for m in finals[-5:]),
                                timeout=30), _logs(workdir)
        graph.spin_until(lambda: False, timeout=1.0)
        report.replace = fallbacks_during(lambda: _stop(procs.pop('obstacle_a')))

        procs['door'] = _start(layout['door_0'].renamed('door'), workdir)
        assert graph.spin_until(lambda: probe.count_publishers(door_out) == 1, timeout=30)
        graph.spin_until(lambda: False, timeout=1.0)
        report.insert = fallbacks_during(
            lambda: _param_set(graph, probe, f'{NS}/sim_node', 'action_topic', door_out))

        def remove():
            _param_set(graph, probe, f'{NS}/sim_node', 'action_topic', obstacle_out)
            _stop(procs.pop('door'))
        report.remove = fallbacks_during(remove)

        def kill():
            procs['obstacle_b'].send_signal(signal.SIGKILL)
            procs.pop('obstacle_b').communicate()
        report.kill_steps, report.kill_fallbacks = steps_and_fallbacks_after(
            kill, steps=int(rate_hz))

        procs['obstacle_c'] = _start(layout['obstacle_0'].renamed('obstacle_c'), workdir)
        assert graph.spin_until(lambda: any(not r.fallback for r in rewards[-3:]), timeout=30)
        graph.spin_until(lambda: False, timeout=0.5)
        report.recovery_steps, report.after_recovery = steps_and_fallbacks_after(
            lambda: None, steps=int(2 * rate_hz))
        assert procs['sim'].poll() is None, 'sim_node died'
        return report
    finally:
        for proc in procs.values():
            _stop(proc)
        graph.close()


def run_lifecycle_swaps(workdir: pathlib.Path, swaps: int, rate_hz: float = 50.0,
                        settle: float = 1.0, phases: list | None = None
                        ) -> tuple[list[int], list[int], int, int]:
    """
    Swap the obstacle module ``swaps`` times, make-before-break through its lifecycle.

    Return (fallbacks in each swap's window, steps in each window, steady-state fallbacks,
    steady-state steps); a window runs from ``activate`` of the new module to ``settle`` s
    after the old one's process ended. ``phases``, when given, receives per swap the fallbacks
    of each phase (activate, action_topic, switched, deactivate, stop, settle).
    """
    phases = [] if phases is None else phases
    task = 'point_mass:reach+obstacle'
    base = random_module(workdir, 'point_mass', 'reach', 1, name='base_a')
    obstacle = random_module(workdir, 'point_mass', 'obstacle', 2, name='obstacle_a')
    procs: dict[str, subprocess.Popen] = {}
    graph = PrivateGraph()
    try:
        probe = graph.add(rclpy.create_node('lifecycle_swap_probe', context=graph.context))
        rewards: list[StepReward] = []
        probe.create_subscription(StepReward, f'{NS}/reward', rewards.append, QOS)
        reports: list[dict] = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: reports.extend(
            {v.key: v.value for v in s.values} for s in msg.status
            if s.name == f'{NS}/sim_node: simulation'), 10)

        def transition(name, label):
            ok, text = lifecycle_set(probe, f'{NS}/{name}', label, timeout=30,
                                     executor=graph.executor)
            assert ok, text + _logs(workdir)

        procs['base'] = _module(base, 'reach', 'base', '', f'{NS}/base/action')
        current = 'obstacle_0'
        procs[current] = _module(obstacle, 'obstacle_0', current, f'{NS}/base/action',
                                 f'{NS}/{current}/action')
        procs['sim'] = rosproc.start(
            'can_sim', 'sim_node', '-r', f'__ns:={NS}', '-p', f'task:={task}',
            '-p', 'mode:=realtime', '-p', f'rate_hz:={rate_hz}', '-p', 'min_subscribers:=2',
            '-p', 'episode_steps:=100000', '-p', f'action_topic:={NS}/{current}/action',
            log=str(workdir / 'sim.log'))
        assert graph.spin_until(lambda: len(rewards) > rate_hz, timeout=60), _logs(workdir)
        first = len(rewards)
        graph.spin_until(lambda: False, timeout=2.0)
        steady = sum(r.fallback for r in rewards[first:]), len(rewards) - first
        fallbacks, steps = [], []
        phases.clear()
        for k in range(1, swaps + 1):
            new = f'obstacle_{k}'
            # Preparation (not measured): a Python process starting takes a core for a second.
            procs[new] = _module(obstacle, 'obstacle_0', new, f'{NS}/base/action',
                                 f'{NS}/{new}/action', '-p', 'autostart:=false')
            transition(new, 'configure')
            graph.spin_until(lambda: False, timeout=0.5)
            start = len(rewards)
            marks = []

            def mark(phase):
                marks.append((phase, sum(r.fallback for r in rewards[start:])))
            transition(new, 'activate')
            mark('activate')
            since = len(reports)
            _param_set(graph, probe, f'{NS}/sim_node', 'action_topic', f'{NS}/{new}/action')
            mark('action_topic')
            # Break only once the downstream has made: sim_node's diagnostics say it takes
            # its action from the new topic and holds no subscription to the old one.
            assert graph.spin_until(lambda: any(
                r.get('action topic') == f'{NS}/{new}/action' and not r.get('switching from')
                for r in reports[since:]), timeout=30), _logs(workdir)
            mark('switched')
            transition(current, 'deactivate')
            mark('deactivate')
            transition(current, 'shutdown')
            _stop(procs.pop(current))
            mark('stop')
            graph.spin_until(lambda: False, timeout=settle)
            mark('settle')
            phases.append({name: n - prev for (name, n), (_, prev)
                           in zip(marks, [('', 0)] + marks[:-1])})
            fallbacks.append(sum(r.fallback for r in rewards[start:]))
            steps.append(len(rewards) - start)
            current = new
        assert procs['sim'].poll() is None, 'sim_node died'
        return fallbacks, steps, steady[0], steady[1]
    finally:
        for proc in procs.values():
            _stop(proc)
        graph.close()


def _logs(workdir: pathlib.Path) -> str:
    """Return the tail of every node's log, for an assertion message."""
    return '\n'.join(f'--- {p.name}\n' + p.read_text()[-1500:]
                     for p in sorted(workdir.glob('*.log')))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


if __name__ == '__main__':
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        print(run(pathlib.Path(tmp)))
    time.sleep(0)
