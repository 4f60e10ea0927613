"""The cascade as a chain of topics: sim_node + attribute_node processes = in-process cascade."""

import signal

from can_msgs.msg import Action
from cascade_reference import assert_chain_matches, chain_modules, replay_in_process, \
    stage_topics
import pytest
import rosproc
from scripted import PrivateGraph, QOS

pytestmark = pytest.mark.ros

NS = '/chain'


def _module_node(path, instance, action_in, action_out, *extra):
    args = ['-r', f'__ns:={NS}', '-r', f'__node:={instance}_module', '-p', f'module:={path}',
            '-p', f'instance:={instance}', '-r', f'action_out:={action_out}']
    if action_in:
        args += ['-r', f'action_in:={action_in}']
    return rosproc.start('can_policy', 'attribute_node', *args, *extra)


def _run_chain(tmp_path, task, kinds, seed=3, steps=25):
    """Start sim_node and one attribute_node per stage; return (sim stderr, actions, states)."""
    paths, instances = chain_modules(tmp_path, task.split(':')[0], kinds)
    topics = stage_topics(NS, instances)
    procs = []
    graph = PrivateGraph()
    try:
        node = graph.add(rclpy_node(graph))
        seen = {t: [] for t in topics}
        for t in topics:
            node.create_subscription(Action, t, seen[t].append, QOS)
        for i, (path, inst) in enumerate(zip(paths, instances)):
            procs.append(_module_node(path, inst, topics[i - 1] if i else '', topics[i]))
        # The probe must see every stage's output from step 0: wait until each is matched.
        assert graph.spin_until(lambda: all(node.count_publishers(t) >= 1 for t in topics),
                                timeout=60)
        graph.spin_until(lambda: False, timeout=1.0)
        sim = rosproc.start('can_sim', 'sim_node', '-r', f'__ns:={NS}', '-p', f'task:={task}',
                            '-p', f'seed:={seed}', '-p', 'mode:=lockstep', '-p',
                            'max_episodes:=1', '-p', f'episode_steps:={steps}',
                            '-p', f'min_subscribers:={len(instances)}', '-p', 'start_delay:=1.0')
        procs.append(sim)
        assert graph.spin_until(lambda: sim.poll() is not None, timeout=120), 'sim did not end'
        graph.spin_until(lambda: False, timeout=0.3)
        _, _, err = rosproc.finish(sim, timeout=10)
        assert sim.returncode == 0, err
        return err, paths, instances, seen, topics
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in procs:
            rosproc.finish(proc, timeout=10)
        graph.close()


def rclpy_node(graph):
    """Return a plain node on the graph's context."""
    import rclpy
    return rclpy.create_node('chain_probe', context=graph.context)


@pytest.mark.parametrize('task, kinds', [
    ('point_mass:reach+obstacle', ['obstacle']),
    ('point_mass:reach+obstacle+door+speed_limit+force',
     ['obstacle', 'door', 'speed_limit', 'force']),
])
def test_lockstep_chain_equals_the_in_process_cascade(tmp_path, task, kinds):
    err, paths, instances, seen, topics = _run_chain(tmp_path, task, kinds)
    assert 'fallbacks=0 rejected=0' in err, err
    final = seen[topics[-1]]
    assert len(final) == 25
    reference = replay_in_process(task, paths, instances, seed=3, n_steps=len(final))
    assert_chain_matches(seen, topics, reference)
