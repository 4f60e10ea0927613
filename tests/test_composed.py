"""The graph in one process (can_bringup.composed) equals the in-process cascade, step for step."""

import subprocess
import time

from can_bringup.composed import ComposedGraph
from can_bringup.graph import cascade
from can_msgs.msg import Action, RobotState
from can_policy.model.inference import load_numpy_module, NumpyCascade
from can_policy.model.shipped import resolve_module
from can_sim.env import make_env
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
import rosproc
from scripted import QOS

pytestmark = pytest.mark.ros

TASK = 'point_mass:reach+obstacle+obstacle'
MODULES = {'reach': 'point_mass_base', 'obstacle_0': 'point_mass_obstacle',
           'obstacle_1': 'point_mass_obstacle'}


@pytest.mark.parametrize('intra', [False, True], ids=['middleware', 'intra_process'])
@pytest.mark.parametrize('record', [True, False], ids=['recorded', 'not_recorded'])
def test_one_process_lockstep_run_equals_the_in_process_cascade(tmp_path, record, intra):
    steps, seed = 30, 4
    # min_subscribers: the three modules, the recorder and the probe below.
    graph = cascade(TASK, MODULES, '/composed', recorder=record,
                    sim={'mode': 'lockstep', 'seed': seed, 'max_episodes': 1,
                         'episode_steps': steps, 'start_delay': 0.5,
                         'min_subscribers': 4 + int(record)},
                    recorder_parameters={'output': str(tmp_path / 'bag'),
                                         'discovery_interval': 0.05})
    composed = ComposedGraph(graph, intra_process=intra)
    # The speed of a composed chain rests on the EventsExecutor (1.7 ms a 5-module step against
    # 9.4 ms); the recorder's raw subscriptions need the SingleThreadedExecutor.
    # (rclpy.experimental.EventsExecutor is a factory of this C++ class.)
    assert isinstance(composed.executor, SingleThreadedExecutor if record
                      else rclpy_implementation.EventsExecutor)
    try:
        probe = composed.add_probe('composed_probe')
        finals: list[Action] = []
        probe.create_subscription(Action, graph.action_topic('obstacle_1'), finals.append, QOS)
        # Subscribed to the state too, so sim_node waits for the probe before step 0.
        probe.create_subscription(RobotState, '/composed/state/robot', lambda _: None, QOS)
        assert composed.run(timeout=120), composed.sim.summary()
        composed.spin_until(lambda: len(finals) >= steps, timeout=10)
        assert 'fallbacks=0 rejected=0' in composed.sim.summary()
        if intra:
            # Handed over in the process; through the middleware only for the recorder.
            counters = composed.intra.counters
            assert counters['handed'] > 10 * steps and counters['dropped'] == 0, counters
            assert (counters['published'] > 0) == record, counters
    finally:
        composed.close()
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file() == record
    env = make_env(TASK, num_envs=1)
    env.reset(seed=seed, random_level=1.0)
    reference = NumpyCascade([(load_numpy_module(str(resolve_module(MODULES[inst]))), inst)
                              for inst in env.instances])
    assert [m.step for m in finals] == list(range(steps))
    for msg in finals:
        out = reference.act({inst: env.observe(inst)[0] for inst in env.instances})
        np.testing.assert_array_equal(msg.action, out.action)
        env.step(out.action[None, :])


def test_composed_executable_runs_a_realtime_loop_from_sim_params():
    # --sim-param reaches sim_node: a realtime loop (its summary counts late ticks), 20 steps.
    done = subprocess.run(
        [rosproc.executable('can_bringup', 'composed'), '--task', 'point_mass:reach',
         '--modules', 'reach=point_mass_base', '--namespace', '/composed_rt',
         '--sim-param', 'mode:=realtime', '--sim-param', 'rate_hz:=50.0',
         '--sim-param', 'episode_steps:=20', '--sim-param', 'start_delay:=0.3'],
        capture_output=True, text=True, timeout=120)
    err = done.stderr
    assert done.returncode == 0, err
    summary = [line for line in err.splitlines() if line.startswith('composed: steps=')]
    assert len(summary) == 1, err
    assert 'steps=20 episodes=1' in summary[0] and 'late_ticks=' in summary[0], summary


@pytest.mark.parametrize('args, message', [
    (['--sim-param', 'rate_hz'], 'expected INSTANCE=MODULE or NAME:=VALUE, got rate_hz'),
    (['--sim-param', 'rate_hz:=abc'], "parameter 'rate_hz' must be a number, got 'abc'"),
], ids=['no_separator', 'not_a_number'])
def test_composed_executable_names_a_bad_sim_param_in_one_line(args, message):
    done = subprocess.run(
        [rosproc.executable('can_bringup', 'composed'), '--task', 'point_mass:reach',
         '--modules', 'reach=point_mass_base', '--namespace', '/composed_bad', *args],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert message in lines[-1], done.stderr
    assert 'Traceback' not in done.stderr + done.stdout


def test_composed_executable_prints_its_counters_at_ctrl_c(tmp_path):
    log = tmp_path / 'composed.log'
    with open(log, 'w') as stream:
        proc = subprocess.Popen(
            [rosproc.executable('can_bringup', 'composed'), '--task', 'point_mass:reach',
             '--modules', 'reach=point_mass_base', '--namespace', '/composed_int',
             '--episodes', '1000', '--sim-param', 'mode:=realtime', '--sim-param', 'rate_hz:=50.0',
             '--sim-param', 'episode_steps:=1000000', '--sim-param', 'start_delay:=0.3'],
            stdout=stream, stderr=subprocess.STDOUT, text=True)
    try:
        # Start-up (imports, the first participant) takes seconds on a loaded machine: wait
        # for sim_node's first line, then let it take some steps at 50 Hz.
        assert rosproc.wait_until(lambda: 'in realtime mode' in log.read_text()
                                  or proc.poll() is not None, timeout=60), log.read_text()
        time.sleep(2.0)
        assert proc.poll() is None, log.read_text()
    finally:
        code, _, _ = rosproc.interrupt(proc)
    text = log.read_text()
    assert code == 0, text
    summary = [line for line in text.splitlines() if line.startswith('composed: steps=')]
    assert len(summary) == 1, text
    assert int(summary[0].split()[1].split('=')[1]) > 0, summary
    assert 'Traceback' not in text and 'remap rule' not in text, text
