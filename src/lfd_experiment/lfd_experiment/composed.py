"""Several of the graph's nodes in one process, spun by one events executor (the rclpy way of
composing nodes, as ros2/examples' examples_rclpy_executors/composed.py does):

    ros2 run lfd_experiment composed simulator learner --ros-args --params-file lfd.yaml
    ros2 run lfd_experiment composed teacher critic recorder --ros-args --params-file lfd.yaml

Each node is the one its own executable runs, with its own name, parameters, topics and
services; their messages to each other still go over DDS, delivered within the process. The
experiment runs its nodes in those two processes: the lockstep chain of most steps (simulator
-> learner -> simulator) then waits for no other process, and the chain's messages go to one
process of readers instead of three (bench/bench_experiment.py).

The critic and the learner cannot share a process: the critic's critique callback waits for
the learner's answer, which a learner spun by the same executor could not give. The recorder,
composed, takes its messages every take_period (alone it waits for them). ROS arguments apply
to every node of the process: give node-specific parameters in a parameter file's node
sections, or as `-p node:name:=value`.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable

from lfd_bag.bag_writer import BagError
from lfd_bag.recorder_node import Recorder
from lfd_critic.critic_node import CriticNode
from lfd_learner.learner_node import LearnerNode
from lfd_learner.nodes import spin_nodes
from lfd_sim.sim_node import SimulatorNode
from lfd_sim.teacher_node import TeacherNode
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

NODES: dict[str, Callable[[], Node]] = {
    "simulator": SimulatorNode,
    "teacher": TeacherNode,
    "learner": LearnerNode,
    "critic": CriticNode,
    "recorder": Recorder,
}


def _problem(names: list[str]) -> str | None:
    if not names:
        return "no node named"
    if unknown := [name for name in names if name not in NODES]:
        return f"unknown node {unknown[0]!r}"
    if len(set(names)) < len(names):
        return "a node named twice"
    if {"critic", "learner"} <= set(names):
        return "the critic and the learner cannot share a process (the critic waits for its answers)"
    return None


def main(args: list[str] | None = None) -> None:
    args = sys.argv if args is None else args
    names = remove_ros_args(args)[1:]
    if problem := _problem(names):
        print(f"composed: error: {problem}; name each once, of {', '.join(NODES)}", file=sys.stderr)
        raise SystemExit(2)
    # As the recorder's own main: rclpy's handler ends the spin on SIGINT, and no
    # KeyboardInterrupt half-writes a message to the bag.
    signal.signal(signal.SIGINT, lambda signum, frame: None)
    spin_nodes([NODES[name] for name in names], args, startup_errors=(BagError,))


if __name__ == "__main__":
    main()
