"""Build script of can_ros (ament_python): console scripts go to lib/can_ros."""

from setuptools import find_packages, setup

package_name = 'can_ros'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_control.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='CAN stack developers',
    maintainer_email='can-stack@example.org',
    description='Node plumbing of the CAN stack (run_node, QoS, parameters, stamps, '
                'diagnostics) and the topic, param and lifecycle tools.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lifecycle_get = can_ros.lifecycle_tools:get_main',
            'lifecycle_set = can_ros.lifecycle_tools:set_main',
            'param_set = can_ros.param_tools:main',
            'topic_echo = can_ros.topic_tools:echo_main',
            'topic_pub = can_ros.topic_tools:pub_main',
            'trigger = can_ros.trigger_tool:main',
        ],
    },
)
