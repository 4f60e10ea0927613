"""Build script of can_policy (ament_python): console scripts go to lib/can_policy."""

import glob

from setuptools import find_packages, setup

package_name = 'can_policy'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob.glob('config/*.yaml')),
        ('share/' + package_name + '/models', glob.glob('models/*.json')
         + glob.glob('models/*.safetensors')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='CAN stack developers',
    maintainer_email='can-stack@example.org',
    description='CAN modules, PPO training (online and from bags) and attribute_node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'attribute_node = can_policy.ros.attribute_node:main',
            'evaluate = can_policy.cli.evaluate:main',
            'train = can_policy.cli.train:main',
            'train_from_bags = can_policy.offline.bag_train:main',
        ],
    },
)
