"""param_set (the `ros2 param set` stand-in) against a running sim_node."""

import signal

import pytest
import rosproc

pytestmark = pytest.mark.ros


def _param_set(*params):
    proc = rosproc.start('can_ros', 'param_set', *[x for p in params for x in ('-p', p)])
    return rosproc.finish(proc, timeout=60)


def test_param_set_moves_and_refuses(tmp_path):
    sim = rosproc.start('can_sim', 'sim_node', '-r', '__ns:=/ps', '-p', 'min_subscribers:=5',
                        log=str(tmp_path / 'sim.log'))
    try:
        code, out, err = _param_set('node:=/ps/sim_node', 'name:=action_topic',
                                    'value:=/ps/elsewhere')
        assert code == 0 and 'successful' in out, out + err
        code, out, err = _param_set('node:=/ps/sim_node', 'name:=paused', 'value:=true')
        assert code == 0, out + err
        code, _, err = _param_set('node:=/ps/sim_node', 'name:=task', 'value:=x')
        assert code == 1 and 'read-only parameter: task' in err, err
        code, _, err = _param_set('node:=/ps/sim_node', 'name:=random_level', 'value:=2.0')
        assert code == 1 and 'read-only' in err, err
        code, _, err = _param_set('node:=/ps/no_such_node', 'name:=x', 'value:=1',
                                  'timeout:=2.0')
        assert code == 1 and 'set_parameters is not available' in err, err
        code, _, err = _param_set('name:=x')
        assert code == 2 and "'node'" in err
    finally:
        sim.send_signal(signal.SIGINT)
        code, _, log = rosproc.finish(sim, timeout=20)
    assert code == 0, log
    assert 'action subscription moves to /ps/elsewhere' in log and 'paused' in log
