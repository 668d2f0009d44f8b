"""Play a recorded bag back onto its topics; with `interface` set, also run φ (and the
policy) on the replayed raw state, which then publishes obs in place of the recorded one:

    ros2 launch limen_ros replay.launch.py bag:=bags/gridworld-easy-c0000/bag
    ros2 launch limen_ros replay.launch.py bag:=bags/gridworld-easy-c0000/bag \
        interface:=bags/gridworld-easy-c0000/policy/interface.py task:=gridworld-easy

Settings: config/replay.yaml and config/phi.yaml; an argument given here wins over the
file, one left empty keeps the file's value.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

CONFIG = os.path.join(get_package_share_directory("limen_ros"), "config")
PHI_OUTPUTS = "obs,action,reward"  # what φ (and the policy) publish: not replayed under φ


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    # Plain Python values: launch_ros keeps their types (a path stays a string).
    replay = {"bag": arg("bag")}
    if arg("rate"):
        try:
            replay["rate"] = float(arg("rate"))
        except ValueError:
            raise ValueError(f"rate:={arg('rate')!r}: give times the recorded rate (0: as "
                             "fast as possible)") from None
    with_phi = bool(arg("interface"))
    exclude = ",".join(s for s in (arg("exclude"), PHI_OUTPUTS if with_phi else "") if s)
    if exclude:
        replay["exclude"] = exclude
    nodes = [Node(package="limen_ros", executable="replay", name="limen_replay", output="screen",
                  parameters=[arg("replay_params"), replay])]
    if with_phi:
        phi = {k: arg(k) for k in ("task", "interface", "policy") if arg(k)}
        nodes.append(Node(package="limen_ros", executable="phi", name="limen_phi",
                          output="screen", parameters=[arg("phi_params"), phi]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("bag", description="a rosbag2 folder written by LIMEN"),
        DeclareLaunchArgument("rate", default_value="",
                              description="times the recorded rate; 0 as fast as possible"),
        DeclareLaunchArgument("exclude", default_value="", description="topics not played"),
        DeclareLaunchArgument("interface", default_value="", description="run φ on the replay"),
        DeclareLaunchArgument("task", default_value="", description="empty: phi.yaml's"),
        DeclareLaunchArgument("policy", default_value=""),
        DeclareLaunchArgument("replay_params", default_value=os.path.join(CONFIG, "replay.yaml")),
        DeclareLaunchArgument("phi_params", default_value=os.path.join(CONFIG, "phi.yaml")),
        OpaqueFunction(function=_nodes),
    ])
