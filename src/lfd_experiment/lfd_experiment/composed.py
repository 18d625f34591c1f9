"""Several of the graph's nodes in one process, spun by one events executor (the rclpy way of
composing nodes, as ros2/examples' examples_rclpy_executors/composed.py does):

    ros2 run lfd_experiment composed simulator teacher learner --ros-args --params-file lfd.yaml

Each node is the one its own executable runs, with its own name, parameters, topics and
services; their messages to each other still go over DDS, delivered within the process. The
experiment runs the lockstep chain (simulator -> driver -> simulator) this way: a step then
waits for no other process, which takes about a third off its wall time (bench/).

The critic and the recorder run on their own: the critic's critique callback waits for the
learner's answer, which a learner spun by the same executor could not give, and the recorder
takes its messages in a loop of its own. ROS arguments apply to every node of
the process: give node-specific parameters in a parameter file's node sections, or as
`-p node:name:=value`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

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
}


def main(args: list[str] | None = None) -> None:
    args = sys.argv if args is None else args
    names = remove_ros_args(args)[1:]
    unknown = [name for name in names if name not in NODES]
    if not names or unknown or len(set(names)) < len(names):
        problem = (f"unknown node {unknown[0]!r}" if unknown else "a node named twice" if names
                   else "no node named")
        print(f"composed: error: {problem}; name each once, of {', '.join(NODES)}", file=sys.stderr)
        raise SystemExit(2)
    spin_nodes([NODES[name] for name in names], args)


if __name__ == "__main__":
    main()
