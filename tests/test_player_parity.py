"""Player options and services users know from ros2 bag play, on a real player process."""

from can_bag import BagWriter, TopicMetadata, WriterOptions
from can_msgs.msg import Action
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
import rosproc
from scripted import call_once, call_until_answered, PrivateGraph
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros
T0 = 1_700_000_000 * 10**9
SPACING_NS = 50_000_000


def _bag(path):
    with BagWriter(path, WriterOptions(chunk_size=512)) as writer:
        for topic in ('/pp/keep', '/pp/skip'):
            writer.add_topic(TopicMetadata(topic, 'can_msgs/msg/Action'))
        for step in range(40):
            for topic in ('/pp/keep', '/pp/skip'):
                writer.write(topic, serialize_message(Action(step=step)),
                             T0 + step * SPACING_NS)
    return path


def _call(graph, client, request):
    response = call_once(graph, client, request, timeout=30)
    assert response is not None, f'{client.srv_name}: no answer in 30 s'
    return response


def _double(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def test_player_pauses_steps_seeks_clocks_and_stops_at_the_duration(tmp_path):
    bag = _bag(tmp_path / 'bag')
    player = rosproc.start('can_bag', 'player', '-p', f'bag:={bag}', '-p', 'exclude:=skip',
                           '-p', 'start_paused:=true', '-p', 'playback_duration:=1.0',
                           '-p', 'clock:=50.0', '-p', 'wait_subscribers:=1',
                           '-p', 'wait_timeout:=30.0', '-p', 'progress_interval:=0.2',
                           log=str(tmp_path / 'player.log'))
    graph = PrivateGraph()
    steps, clocks = [], []
    try:
        node = graph.add(rclpy.create_node('pp_probe', context=graph.context))
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Action, '/pp/keep', lambda m: steps.append(m.step), qos)
        node.create_subscription(Action, '/pp/skip', lambda m: steps.append(-1), qos)
        node.create_subscription(
            Clock, '/clock',
            lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
        trigger = {name: node.create_client(Trigger, f'/player/{name}')
                   for name in ('play_next', 'resume', 'is_paused', 'pause')}
        params = node.create_client(SetParameters, '/player/set_parameters')
        assert graph.spin_until(trigger['is_paused'].service_is_ready, 30)
        paused = call_until_answered(graph, trigger['is_paused'], Trigger.Request(), timeout=30)
        assert paused is not None and paused.message == 'paused', paused
        graph.spin_until(lambda: False, 0.5)
        assert steps == []  # start_paused: nothing before resume or play_next
        assert _call(graph, trigger['play_next'], Trigger.Request()).success
        assert graph.spin_until(lambda: steps == [0], 10), steps
        # seek (s from the bag start) and set_rate are runtime parameters.
        result = _call(graph, params, SetParameters.Request(
            parameters=[_double('seek', 0.5), _double('rate', 2.0)]))
        assert all(r.successful for r in result.results)
        refused = _call(graph, params, SetParameters.Request(parameters=[_double('rate', -1.0)]))
        assert not refused.results[0].successful
        assert _call(graph, trigger['resume'], Trigger.Request()).message == 'playing'
        assert graph.spin_until(lambda: player.poll() is not None, 30)
        graph.spin_until(lambda: False, 0.3)
    finally:
        graph.close()
        # A failure above leaves the player paused: stop it, or it publishes into later tests.
        code, _, log = rosproc.interrupt(player, timeout=30)
    assert code == 0, log
    # play_next gave step 0; the seek jumped to 0.5 s (step 10); the duration ends at 1.0 s.
    assert steps == [0] + list(range(10, 20)), steps
    assert clocks and all(T0 <= c <= T0 + 10**9 for c in clocks)
    assert clocks == sorted(clocks) and max(clocks) >= T0 + 19 * SPACING_NS
    assert 'playing (paused): bag time 0.000 s (0 %)' in log and '%), ' in log, log
