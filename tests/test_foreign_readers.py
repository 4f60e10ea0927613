"""The shipped demo bags decode, every message, with readers that are not the project's."""

import json
import pathlib
import shutil
import subprocess

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEMO = ROOT / 'bags' / 'point_mass_obstacle_demo'
BAGS = [DEMO / 'obstacle', DEMO / 'zero_shot_two_obstacles']
FOXGLOVE = ROOT / 'tools' / 'foxglove_reader'
NEW_TYPES = {'visualization_msgs/msg/MarkerArray', 'sensor_msgs/msg/JointState',
             'geometry_msgs/msg/PoseStamped', 'geometry_msgs/msg/TransformStamped',
             'rosgraph_msgs/msg/Clock', 'diagnostic_msgs/msg/DiagnosticArray'}


def _rosbags_decode(bag: pathlib.Path) -> dict[str, list]:
    """Decode every message with rosbags, its types built from the bag's own definitions."""
    store = get_typestore(Stores.EMPTY)
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        types = {}
        for connection in reader.connections:
            # msgdef holds the type and, after '=' lines, each dependency: split them.
            text = connection.msgdef.data
            parts = text.split('=' * 80 + '\n')
            types.update(get_types_from_msg(parts[0], connection.msgtype))
            for part in parts[1:]:
                header, _, body = part.partition('\n')
                name = header.removeprefix('MSG: ').strip()
                types.update(get_types_from_msg(body, name if '/msg/' in name
                                                else name.replace('/', '/msg/', 1)))
        store.register(types)
        for connection, _, raw in reader.messages():
            out.setdefault(connection.msgtype, []).append(
                store.deserialize_cdr(raw, connection.msgtype))
    return out


@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.name)
def test_rosbags_decodes_every_message_of_the_shipped_bags(bag):
    decoded = _rosbags_decode(bag)
    assert NEW_TYPES <= set(decoded)
    states = decoded['can_msgs/msg/RobotState']
    assert all(s.header.frame_id == 'world' for s in states)
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in decoded['rosgraph_msgs/msg/Clock']]
    assert stamps == clock  # one /clock per step, the step's stamp
    markers = decoded['visualization_msgs/msg/MarkerArray'][-1].markers
    assert {m.ns for m in markers[1:]} >= {'target', 'robot', 'obstacle_0'}
    assert decoded['sensor_msgs/msg/JointState'][0].name == ['root_x', 'root_y']
    names = {s.name for a in decoded['diagnostic_msgs/msg/DiagnosticArray'] for s in a.status}
    assert any(n.endswith('sim_node: simulation') for n in names)


@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.name)
def test_mcap_ros2_decodes_every_message_of_the_shipped_bags(bag):
    counts: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, _, _, message in reader.iter_decoded_messages():
                counts[schema.name] = counts.get(schema.name, 0) + 1
                assert message is not None
    assert NEW_TYPES <= set(counts)


@pytest.mark.skipif(shutil.which('node') is None or not (FOXGLOVE / 'node_modules').exists(),
                    reason='needs node and `npm ci --prefix tools/foxglove_reader` (setup.sh)')
@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.name)
def test_foxglove_libraries_decode_every_message_of_the_shipped_bags(bag):
    files = [str(p) for p in sorted(bag.glob('*.mcap'))]
    done = subprocess.run(['node', str(FOXGLOVE / 'decode.mjs'), *files], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    topics = json.loads(done.stdout)
    assert NEW_TYPES <= {t['schema'] for t in topics.values()}
    robot = next(t for name, t in topics.items() if name.endswith('/state/robot'))
    assert robot['first']['header']['frame_id'] == 'world'
    assert sum(t['count'] for t in topics.values()) == sum(
        int(line.split(':')[1]) for line in (bag / 'metadata.yaml').read_text().splitlines()
        if line.strip().startswith('message_count:') and line.startswith('  message_count'))
