"""What the graph's nodes share: every topic's QoS, and spin(), the body of each node's main().

QoS of the topics (the README's topic table):
    odom, ball     in lockstep the simulator's writers keep all (STATE_LOCKSTEP_QOS): a reader
                   that falls behind holds the simulation back instead of losing steps; in real
                   time, like a base driver, the newest states (STATE_REALTIME_QOS)
    inputs         the controllers and the critic take odom and ball reliably, all kept until
                   taken (INPUT_QOS): nothing is dropped while a callback runs long (a memory
                   save) or the machine is busy; a real driver's keep-last writer is not held
                   back by it
    cmd_vel        all kept (COMMAND_QOS): a demonstration is recorded from the commands, and
                   every one must reach the recorder
    /clock         as the lockstep states
    lfd/decision   all kept (DECISION_QOS): the critic and the recorder need every decision
    lfd/episode, lfd/critique, lfd/demonstration
                   reliable, the last 100 kept for nodes that join later (EVENT_QOS)
    lfd/memory     latched: the last status for nodes that join later (STATUS_QOS)
    lfd/scene      reliable, the last 10 (SCENE_QOS); views read odom and ball lossy (VIEW_QOS),
                   so that a view never holds back a lockstep simulator
    /clock of a replay  the player's: best effort, the last one (REPLAY_CLOCK_QOS, as `ros2 bag
                   play --clock` offers it)
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
INPUT_QOS = _ALL
STATE_LOCKSTEP_QOS = _ALL
STATE_REALTIME_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_QOS = _ALL
DECISION_QOS = _ALL
EVENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
SCENE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
VIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
REPLAY_CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def spin(node_factory: Callable[[], Node], args: list[str] | None = None,
         executor_type: Callable[[], Executor] = EventsExecutor) -> None:
    """main() of a node: init, spin until Ctrl-C or shutdown, clean up (ros2/examples style).

    The events executor halves the per-step cost of the lockstep graph (bench/); in rclpy 7.1
    it completes no client futures, so a node that awaits its calls' answers in callbacks
    takes rclpy's SingleThreadedExecutor (executor_type)."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        # The events executor's spin() of rclpy 7.1 stops serving callbacks here, spin_once()
        # does not.
        executor = executor_type()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
