"""ament_python package set-up: works under colcon (share/ and lib/ layout) and under pip."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'orthoglide_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.xml')
         + glob('config/*.json')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/programs', glob('programs/*.ngc')),
    ],
    python_requires='>=3.11',
    install_requires=[
        'setuptools',
        'numpy',
        'pyyaml',
        'matplotlib',
        'ruckig',
        'mcap',
        'mcap-ros2-support',
        'zstandard',
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels; a colcon workspace gets these from the ROS install instead.
        'ros': [
            'ros-jazzy-rclpy',
            'ros-jazzy-common-interfaces',
            'ros-jazzy-rmw-fastrtps-cpp',
        ],
        # The operator panel (aiohttp) and the live Foxglove stream (foxglove-sdk).
        'panel': ['aiohttp', 'foxglove-sdk'],
        # websockets: the Foxglove test client; playwright drives Debian's chromium.
        'test': ['pytest', 'hypothesis', 'rosbags', 'scipy', 'toppra', 'websockets', 'playwright'],
    },
    package_data={f'{PACKAGE}.panel': ['static/*']},
    zip_safe=False,
    maintainer='orthoglide_ros developers',
    maintainer_email='dev@orthoglide-ros.invalid',
    description='ROS 2 controller for the Orthoglide parallel kinematic machine tool',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'orthoglide = orthoglide_ros.cli:main',
            'driver_node = orthoglide_ros.nodes.driver_node:main',
            'recorder_node = orthoglide_ros.nodes.recorder_node:main',
            'replay_node = orthoglide_ros.nodes.replay_node:main',
            'trajectory_node = orthoglide_ros.nodes.trajectory_node:main',
            'kinematics_node = orthoglide_ros.nodes.kinematics_node:main',
            'ik_node = orthoglide_ros.nodes.kinematics_node:main',   # the old name, kept for users
            'guard_node = orthoglide_ros.nodes.guard_node:main',
            'foxglove_node = orthoglide_ros.nodes.foxglove_node:main',
        ],
    },
)
