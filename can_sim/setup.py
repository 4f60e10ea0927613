"""Build script of can_sim (ament_python): console scripts go to lib/can_sim for ros2 run."""

import glob

from setuptools import find_packages, setup

package_name = 'can_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['models/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob.glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='CAN stack developers',
    maintainer_email='can-stack@example.org',
    description='MuJoCo simulator of the CAN stack and its ROS 2 node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = can_sim.ros.sim_node:main',
        ],
    },
)
