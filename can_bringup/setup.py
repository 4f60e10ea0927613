"""Build script of can_bringup (ament_python): console scripts go to lib/can_bringup."""

from setuptools import find_packages, setup

package_name = 'can_bringup'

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
    description='The CAN graph: its description, the compose launcher, the demo and the PPO loop.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'compose_up = can_bringup.compose_launcher:main',
            'composed = can_bringup.composed:main',
            'demo = can_bringup.demo:main',
            'ppo_loop = can_bringup.ppo_loop:main',
        ],
    },
)
