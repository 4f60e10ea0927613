"""The Fast DDS profile every CAN stack process runs with (can_ros.dds_profile)."""

import os
import subprocess
import sys

from can_ros.dds_profile import CONTROL_PROFILE, use_control_profile
import pytest


def test_the_profile_is_set_unless_the_user_chose_otherwise():
    env = {}
    assert use_control_profile(env) == CONTROL_PROFILE
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': CONTROL_PROFILE}
    mine = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/my_profiles.xml'}
    assert use_control_profile(mine) is None
    assert mine == {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/my_profiles.xml'}
    newer = {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/my_profiles.xml'}
    assert use_control_profile(newer) is None and 'FASTRTPS_DEFAULT_PROFILES_FILE' not in newer
    cyclone = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert use_control_profile(cyclone) is None and len(cyclone) == 1
    assert use_control_profile({'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'})


@pytest.mark.ros
def test_a_node_process_loads_the_profile_without_a_complaint():
    # Fast DDS prints an XMLPARSER or XMLProfileManager error (on stdout) for a file it cannot
    # use, and goes on with its defaults: a node's process must print none, and pass the path on.
    code = ('import os, rclpy\n'
            'from can_ros.node_main import init_ros\n'
            "init_ros('probe', [])\n"
            "node = rclpy.create_node('probe')\n"
            "node.create_publisher(__import__('std_msgs.msg').msg.String, 'x', 10)\n"
            "print(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])\n"
            'node.destroy_node()\n'
            'rclpy.try_shutdown()\n')
    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')}
    done = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'Error' not in done.stdout + done.stderr, done.stdout + done.stderr
    assert os.path.samefile(done.stdout.strip(), CONTROL_PROFILE), done.stdout


def test_the_profile_sets_a_50_ms_heartbeat_and_nothing_else():
    import xml.etree.ElementTree as ET
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(CONTROL_PROFILE).getroot()
    writers = root.findall('p:data_writer', ns)
    assert len(root) == 1 and len(writers) == 1
    assert writers[0].get('is_default_profile') == 'true'
    period = writers[0].find('p:times/p:heartbeatPeriod', ns)
    assert (period.find('p:sec', ns).text, period.find('p:nanosec', ns).text) == ('0', '50000000')
    assert [child.tag.split('}')[1] for child in writers[0]] == ['times']
