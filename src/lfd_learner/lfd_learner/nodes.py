"""What the graph's nodes share: every topic's QoS, init() and spin(), the body of each node's
main() (spin_nodes: of a process of several), with exit_with_error for a node that cannot start.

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
    lfd/episode_record  reliable, the last 10 kept for nodes that join later (RECORD_QOS)
    lfd/scene      reliable, the last 10 (SCENE_QOS); views read odom and ball lossy (VIEW_QOS),
                   so that a view never holds back a lockstep simulator
    /clock of a replay  the player's: best effort, the last one (REPLAY_CLOCK_QOS, as `ros2 bag
                   play --clock` offers it)

Services take rclpy's default; one whose request must not be carried out late (after a network
partition, when its caller has given up) takes request_qos, with a lifespan.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, Protocol, runtime_checkable

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lfd_learner.parameter_file import installed_config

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
RECORD_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
SCENE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
VIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
REPLAY_CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


IDLE_TAKE_PERIOD = 0.1  # s: an inbox's queues hold far more than this of a lockstep run

# What a node refuses to start on: bad parameters, ROS arguments (RCLError from rclpy.init),
# names or files (a memory file that is not one, a missing initial-conditions file).
STARTUP_ERRORS = (ValueError, OSError, ParameterException, NameValidationException, _rclpy.RCLError)


@runtime_checkable
class TakesInBatches(Protocol):
    """A node that takes messages of its own in batches (an Inbox, lfd_learner/inbox.py)."""

    take_period: float  # s between takes while messages come
    idle_take_period: float  # s to the next take after one that found none

    def take(self) -> bool:
        """Take the messages waiting; whether there were any."""


def exit_with_error(error: Exception) -> NoReturn:
    """One line naming the problem on stderr, and exit status 1 (no traceback)."""
    rclpy.try_shutdown()
    print(f"{Path(sys.argv[0]).name}: error: {' '.join(str(error).split())}", file=sys.stderr)
    raise SystemExit(1)


def request_qos(lifespan: float) -> QoSProfile:
    """rclpy's default for services (reliable, the last 10, volatile), with requests that arrive
    more than lifespan s (positive) after they were sent dropped."""
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, lifespan=Duration(seconds=lifespan))


def log_info(node: Node, message: str) -> None:
    """node.get_logger().info(message), for the lines of every episode (an END, a robot stopped,
    a critique): rclpy's logger first works out its caller from the stack, 0.35-1.1 ms a call,
    about as long as a lockstep step. The same record through rcutils (the console, /rosout),
    with this function's caller as its source; without rclpy's filters (throttle, once)."""
    logger = node.get_logger()
    if logger.is_enabled_for(LoggingSeverity.INFO):
        caller = sys._getframe(1)
        _rclpy.rclpy_logging_rcutils_log(LoggingSeverity.INFO, logger.name, message,
                                         caller.f_code.co_name, caller.f_code.co_filename,
                                         caller.f_lineno)


def init(args: list[str] | None = None, **kwargs: Any) -> None:
    """rclpy.init(args, **kwargs), the node's Fast DDS profile taken first unless the environment
    names one (config/fastdds.xml: a service's response waits for a client discovered late)."""
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(installed_config("fastdds.xml")))
    rclpy.init(args=args, **kwargs)


def spin(node_factory: Callable[[], Node], args: list[str] | None = None,
         executor_type: Callable[[], Executor] = EventsExecutor) -> None:
    """main() of a node: spin_nodes with one node."""
    spin_nodes([node_factory], args, executor_type)


def spin_nodes(node_factories: Sequence[Callable[[], Node]], args: list[str] | None = None,
               executor_type: Callable[[], Executor] = EventsExecutor,
               startup_errors: tuple[type[Exception], ...] = ()) -> None:
    """main() of a process of nodes: init, make the nodes, spin them in one executor until Ctrl-C
    or shutdown, clean up (ros2/examples style); a node that cannot start (STARTUP_ERRORS, or
    startup_errors of its own) says why in one line and the process exits with status 1.

    The events executor halves the per-step cost of the lockstep graph (bench/); in rclpy 7.1
    it completes no client futures, so a node that awaits its calls' answers in callbacks
    takes rclpy's SingleThreadedExecutor (executor_type). A node that takes messages in
    batches (TakesInBatches) takes them every take_period between the executor's callbacks, or
    after its idle_take_period when the last take found none."""
    nodes: list[Node] = []
    try:
        init(args)
        for factory in node_factories:
            nodes.append(factory())
    except KeyboardInterrupt:
        _destroy(nodes)
        return
    except (*STARTUP_ERRORS, *startup_errors) as error:
        _destroy(nodes)
        exit_with_error(error)
    try:
        # The events executor's spin() of rclpy 7.1 stops serving callbacks here, spin_once()
        # does not.
        executor = executor_type()
        for node in nodes:
            executor.add_node(node)
        batched = [node for node in nodes if isinstance(node, TakesInBatches)]
        due = {id(node): time.monotonic() for node in batched}
        context = rclpy.get_default_context()  # its ok() at every callback: rclpy.ok() costs twice as much
        while context.ok():
            if not batched:
                executor.spin_once(timeout_sec=0.1)
                continue
            executor.spin_once(timeout_sec=max(0.0, min(due.values()) - time.monotonic()))
            for node in batched:
                if time.monotonic() >= due[id(node)]:
                    due[id(node)] = time.monotonic() + (node.take_period if node.take()
                                                        else node.idle_take_period)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # A shutdown between the check of the context and a take ends in this error.
        if rclpy.ok():
            raise
    finally:
        _destroy(nodes)


def _destroy(nodes: list[Node]) -> None:
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
