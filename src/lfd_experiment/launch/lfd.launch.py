"""The lfd graph in one command, for `ros2 launch` on a full ROS 2 Jazzy install:

    ros2 launch lfd_experiment lfd.launch.py                       # simulator, teacher, learner, critic
    ros2 launch lfd_experiment lfd.launch.py clock_mode:=lockstep  # on sim time
    ros2 launch lfd_experiment lfd.launch.py memory_file:=memory.npz nodes:=simulator,learner,critic,page

Arguments (ARGUMENTS below): params_file, the parameter file of every node (default lfd_learner's
installed config/lfd.yaml); clock_mode, realtime or lockstep (the simulator's, with use_sim_time
for the other nodes in lockstep); memory_file, the learner's memory (default: the parameter
file's), relative to the directory `ros2 launch` runs in; nodes, which to start, by the names in
NODES, comma-separated.

Each node gets the parameter file, then its overrides (overrides()) as a dictionary, which
launch_ros writes into a file of its own under the node's name: so they win over the node's
section of the parameter file, as `-p node:name:=value` does. Paths in that file are absolute
(the file lies in /tmp).

launch is not on PyPI, so this file was not run here: test/test_launch.py reads NODES and
overrides() (this module imports launch only inside generate_launch_description) and checks
them against the packages' installed executables, the nodes' sections of config/lfd.yaml and
the parameters the nodes declare; it compiles the whole file.
"""

from __future__ import annotations

import os
from typing import Any

NODES = {  # the node's name: (package, executable)
    "simulator": ("lfd_sim", "simulator"),
    "teacher": ("lfd_sim", "teacher"),
    "learner": ("lfd_learner", "learner"),
    "critic": ("lfd_critic", "critic"),
    "page": ("lfd_critic", "page"),
    "scene": ("lfd_critic", "scene"),
    "recorder": ("lfd_bag", "recorder"),
}
ARGUMENTS = {  # name: (default, description)
    "params_file": ("", "the parameter file of every node (empty: lfd_learner's config/lfd.yaml)"),
    "clock_mode": ("realtime", "realtime, or lockstep: the simulator publishes /clock, the others use it"),
    "memory_file": ("", "the learner's memory file (empty: the parameter file's)"),
    "nodes": ("simulator,teacher,learner,critic", f"which nodes to start, of {', '.join(NODES)}"),
}


def overrides(name: str, clock_mode: str, memory_file: str) -> dict[str, Any]:
    """The parameters a node gets from the launch arguments, over its parameter file's.

    Raises:
        ValueError: an argument that is not one of its choices.
    """
    if clock_mode not in ("realtime", "lockstep"):
        raise ValueError(f"clock_mode must be realtime or lockstep, got {clock_mode!r}")
    parameters: dict[str, Any] = {}
    if name == "simulator":
        parameters["clock_mode"] = clock_mode
    elif clock_mode == "lockstep":
        parameters["use_sim_time"] = True
    if name == "learner" and memory_file:
        parameters["memory_file"] = os.path.abspath(os.path.expanduser(memory_file))
    return parameters


def chosen_nodes(nodes: str) -> list[str]:
    """The node names of the nodes argument, in NODES' order.

    Raises:
        ValueError: a name that is not in NODES.
    """
    names = [name.strip() for name in nodes.split(",") if name.strip()]
    if unknown := [name for name in names if name not in NODES]:
        raise ValueError(f"unknown nodes {', '.join(unknown)}; the nodes are {', '.join(NODES)}")
    return [name for name in NODES if name in names]


def generate_launch_description():
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch_ros.actions import Node

    def nodes(context):
        argument = context.launch_configurations
        params_file = argument["params_file"] or os.path.join(
            get_package_share_directory("lfd_learner"), "config", "lfd.yaml")
        return [Node(package=NODES[name][0], executable=NODES[name][1], name=name, namespace="/",
                     parameters=[params_file, overrides(name, argument["clock_mode"],
                                                        argument["memory_file"])],
                     output="screen")
                for name in chosen_nodes(argument["nodes"])]

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in ARGUMENTS.items()),
        OpaqueFunction(function=nodes),
    ])
