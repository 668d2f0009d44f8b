"""Evolve with N sims on this machine:

    ros2 launch limen_ros evolve.launch.py out:=runs/ros sims:=2 task:=gridworld-easy

Settings come from config/evolve.yaml and config/sim.yaml (or your own files:
evolve_params:=F sim_params:=F); an argument given here wins over the file, one left
empty keeps the file's value. More sims may join from any machine of the ROS domain.
When the evolution is done the launch shuts down.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

CONFIG = os.path.join(get_package_share_directory("limen_ros"), "config")
# Arguments that override the evolve node's parameter of the same name, and their types.
OVERRIDES = {"out": str, "task": str, "iterations": int, "ppo": str, "resume": bool}


def _typed(name, text, kind):
    # Plain Python values: launch_ros keeps their types (a run named "2" stays a string).
    if kind is bool and text in ("true", "false"):
        return text == "true"
    if kind is int and text.isdigit():
        return int(text)
    if kind is str:
        return text
    raise ValueError(f"{name}:={text!r}: expected {kind.__name__}")


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    sims = arg("sims")
    if not sims.isdigit():
        raise ValueError(f"sims:={sims!r}: give the number of sim nodes to start here (0 or more)")
    given = {k: _typed(k, arg(k), kind) for k, kind in OVERRIDES.items() if arg(k)}
    evolve = Node(package="limen_ros", executable="evolve", name="limen_evolve", output="screen",
                  parameters=[arg("evolve_params"), given],
                  on_exit=[Shutdown(reason="the evolution is done")])
    # Sims claim only this run's task when it is given here.
    sim_task = [{"task": given["task"]}] if "task" in given else []
    return [evolve] + [
        Node(package="limen_ros", executable="sim", name=f"limen_sim_{i}", output="screen",
             parameters=[arg("sim_params"), *sim_task])
        for i in range(int(sims))]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("out", default_value="runs/ros", description="the run directory"),
        DeclareLaunchArgument("task", default_value="", description="empty: evolve.yaml's"),
        DeclareLaunchArgument("iterations", default_value="", description="empty: evolve.yaml's"),
        DeclareLaunchArgument("ppo", default_value="",
                              description="the trainer: ours, or a preset of the task (paper)"),
        DeclareLaunchArgument("resume", default_value="", description="true: continue the run"),
        DeclareLaunchArgument("sims", default_value="2", description="sim nodes started here"),
        DeclareLaunchArgument("evolve_params", default_value=os.path.join(CONFIG, "evolve.yaml")),
        DeclareLaunchArgument("sim_params", default_value=os.path.join(CONFIG, "sim.yaml")),
        OpaqueFunction(function=_nodes),
    ])
