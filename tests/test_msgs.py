"""can_msgs: every message and service round-trips, carries its step, and is documented."""

import pathlib

from msg_samples import msg_class, MSG_NAMES, sample_message, srv_class, SRV_NAMES, to_plain
import pytest
from rclpy.serialization import deserialize_message, serialize_message

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_interface_is_listed_in_cmake():
    cmake = (ROOT / 'can_msgs' / 'CMakeLists.txt').read_text()
    for name in MSG_NAMES:
        assert f'"msg/{name}.msg"' in cmake
    for name in SRV_NAMES:
        assert f'"srv/{name}.srv"' in cmake
    assert len(MSG_NAMES) == 7 and SRV_NAMES == ['Reset']


@pytest.mark.parametrize('name', MSG_NAMES)
def test_message_round_trips_through_cdr(name):
    cls = msg_class(name)
    for seed in range(3):
        msg = sample_message(cls, seed)
        data = serialize_message(msg)
        back = deserialize_message(data, cls)
        assert to_plain(back) == to_plain(msg)
        assert to_plain(back) != to_plain(cls())


@pytest.mark.parametrize('part', ['Request', 'Response'])
def test_reset_service_round_trips_through_cdr(part):
    cls = getattr(srv_class('Reset'), part)
    msg = sample_message(cls, 7)
    back = deserialize_message(serialize_message(msg), cls)
    assert to_plain(back) == to_plain(msg)


@pytest.mark.parametrize('name', MSG_NAMES)
def test_every_step_message_carries_episode_and_step(name):
    fields = msg_class(name)().get_fields_and_field_types()
    assert fields['episode'] == 'uint32'
    assert fields['step'] == 'uint64'
    assert fields['stamp_ns'] == 'int64'
    assert fields['header'] == 'std_msgs/Header'
    assert list(fields)[0] == 'header'  # first, as in every standard message


SPATIAL = {'RobotState', 'ObstacleState', 'DoorState'}


@pytest.mark.parametrize('name', MSG_NAMES)
def test_header_comment_names_the_frame(name):
    text = (ROOT / 'can_msgs' / 'msg' / f'{name}.msg').read_text()
    line = next(x for x in text.splitlines() if x.startswith('std_msgs/Header header'))
    assert ("frame_id 'world'" in line) == (name in SPATIAL), line
    assert 'use_sim_time' in text  # the header comment says what the stamp is


@pytest.mark.parametrize('path', sorted((ROOT / 'can_msgs').glob('*/*.*')),
                         ids=lambda p: p.name)
def test_interfaces_are_documented(path):
    lines = path.read_text().splitlines()
    assert lines[0].startswith('# '), f'{path.name} needs a header comment'
    for line in lines:
        code = line.split('#')[0].strip()
        if code and code != '---':
            assert '#' in line, f'{path.name}: field without a comment: {line!r}'


def test_robot_constants():
    cls = msg_class('RobotState')
    assert cls.ROBOT_POINT_MASS == 'point_mass'
    assert cls.ROBOT_ARTICULATED == 'articulated'


def test_byte_fields_convert_to_numbers_and_back():
    from can_ros.convert import dict_to_message, message_to_dict
    from diagnostic_msgs.msg import DiagnosticStatus
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='x')
    plain = message_to_dict(status)
    assert plain['level'] == 1
    assert dict_to_message(DiagnosticStatus, plain).level == DiagnosticStatus.WARN
