"""Build script of can_bag (ament_python): console scripts go to lib/can_bag."""

from setuptools import find_packages, setup

package_name = 'can_bag'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='CAN stack developers',
    maintainer_email='can-stack@example.org',
    description='rosbag2 MCAP reader/writer of the CAN stack and its recorder and player nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bag = can_bag.cli:main',
            'player = can_bag.ros.player_node:main',
            'recorder = can_bag.ros.recorder_node:main',
        ],
    },
)
