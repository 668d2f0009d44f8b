"""Robot side: φ on the raw state topics, and the exported policy on φ's output.

    ros2 launch limen_ros deploy.launch.py task:=go1-push \
        interface:=bags/go1-push-c0000/policy/interface.py policy:=bags/go1-push-c0000/policy

The `phi` node runs the policy itself when `policy` is set (its action on
/limen/<task>/phi_action); without it only φ runs. Settings: config/phi.yaml
(phi_params:=F for your own); an argument given here wins over the file, one left
empty keeps the file's value.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

CONFIG = os.path.join(get_package_share_directory("limen_ros"), "config")
OVERRIDES = ("task", "interface", "policy")  # string parameters of the phi node


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    given = {k: arg(k) for k in OVERRIDES if arg(k)}
    return [Node(package="limen_ros", executable="phi", name="limen_phi", output="screen",
                 parameters=[arg("phi_params"), given])]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("interface", description="the exported interface (.py)"),
        DeclareLaunchArgument("task", default_value="", description="empty: phi.yaml's"),
        DeclareLaunchArgument("policy", default_value="",
                              description="the exported policy folder; empty: phi.yaml's"),
        DeclareLaunchArgument("phi_params", default_value=os.path.join(CONFIG, "phi.yaml")),
        OpaqueFunction(function=_nodes),
    ])
