"""Launch the orthoglide_ros suite in a full ROS 2 Jazzy install (`ros2 launch orthoglide_ros
orthoglide.launch.py`); `orthoglide bringup` starts the same node set where launch is missing.

Arguments: config (parameter file, default the installed config/orthoglide.yaml), namespace.
The driver starts disabled: enable and home it with
`ros2 service call /driver/enable std_srvs/srv/SetBool "{data: true}"` and
`ros2 service call /driver/home std_srvs/srv/Trigger`.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from orthoglide_ros.nodes import SUITE    # the node set of `orthoglide bringup` (no rclpy)


def generate_launch_description() -> LaunchDescription:
    config = LaunchConfiguration('config')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', description='ROS parameter file with the machine description',
            default_value=PathJoinSubstitution(
                [FindPackageShare('orthoglide_ros'), 'config', 'orthoglide.yaml'])),
        DeclareLaunchArgument('namespace', default_value='', description='namespace of the suite'),
        *[Node(package='orthoglide_ros', executable=executable, name=name, namespace=namespace,
               parameters=[config], output='screen', emulate_tty=True)
          for executable, name in SUITE],
    ])
