"""``ros2 topic echo`` output shapes of the stand-in, for message types with awkward fields."""

import json

from can_ros.cli.topic import format_message
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def _diagnostics() -> DiagnosticArray:
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='sim_node: simulation',
                              message='1 fallback', hardware_id='',
                              values=[KeyValue(key='fallbacks', value='1')])
    return DiagnosticArray(status=[status])


def test_json_writes_a_byte_field_as_its_integer():
    # DiagnosticStatus.level is a ROS byte: rclpy gives bytes of length 1.
    out = json.loads(format_message(_diagnostics(), 'json'))
    assert out['status'][0]['level'] == 1  # WARN
    assert out['status'][0]['values'] == [{'key': 'fallbacks', 'value': '1'}]


def test_yaml_and_csv_write_the_same_message():
    assert 'sim_node: simulation' in format_message(_diagnostics(), 'yaml')
    assert 'fallbacks' in format_message(_diagnostics(), 'csv')
