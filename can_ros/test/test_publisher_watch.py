"""PublisherWatch names the publishing nodes, and waits while discovery has not named them."""

from types import SimpleNamespace

from can_ros.publisher_watch import PublisherWatch, UNKNOWN_NODE_NAME


class _Graph:
    """What PublisherWatch reads of a node: the publishers' info and a logger."""

    def __init__(self):
        self.infos = []
        self.warned = []

    def create_timer(self, period, callback):
        return None

    def get_publishers_info_by_topic(self, topic):
        return list(self.infos)

    def get_logger(self):
        return SimpleNamespace(warning=self.warned.append)


def _info(name, namespace='/race'):
    return SimpleNamespace(node_name=name, node_namespace=namespace)


def test_a_second_publisher_is_named_once_discovery_has_named_it():
    graph = _Graph()
    watch = PublisherWatch(graph, lambda: '/race/action')
    graph.infos = [_info('scripted_controller')]
    watch.check()
    assert graph.warned == [] and watch.publishers == ('/race/scripted_controller',)
    # Endpoints first, names later: no warning naming an unknown node, and none lost.
    graph.infos.append(_info(UNKNOWN_NODE_NAME, '/'))
    watch.check()
    assert graph.warned == [] and watch.publishers == ('/race/scripted_controller',)
    graph.infos[1] = _info('racer')
    watch.check()
    assert len(graph.warned) == 1 and watch.warnings == 1
    assert graph.warned[0].startswith(
        '2 publishers on /race/action: /race/racer, /race/scripted_controller.')
    watch.check()  # the same two: no second warning
    assert watch.warnings == 1
    assert watch.values['action_publishers'] == '2'
