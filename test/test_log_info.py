"""log_info (lfd_learner/nodes.py), the nodes' INFO line of every episode: the same record as
rclpy's logger gives, on /rosout (and the console), named for its caller."""

from __future__ import annotations

from lfd_learner.nodes import log_info
from rcl_interfaces.msg import Log
from rclpy.logging import LoggingSeverity
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import spinning_node, wait_for

TIMEOUT = 30.0
# /rosout's QoS (rcl's rosout publisher)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_log_info_gives_the_record_rclpys_logger_gives() -> None:
    with spinning_node("log_info_test") as node:
        received: list[Log] = []
        node.create_subscription(Log, "/rosout", received.append, ROSOUT_QOS)

        def ours() -> list[Log]:
            return [msg for msg in received if msg.name == "log_info_test"]

        node.get_logger().info("from rclpy's logger")
        log_info(node, "from log_info")
        node.get_logger().set_level(LoggingSeverity.WARN)
        log_info(node, "below the logger's level")
        node.get_logger().warning("the last line")
        assert wait_for(lambda: len(ours()) >= 3, TIMEOUT), [msg.msg for msg in received]
    rclpy_line, line, last = ours()
    assert [rclpy_line.msg, line.msg, last.msg] == ["from rclpy's logger", "from log_info", "the last line"]
    assert line.level == rclpy_line.level == Log.INFO
    assert (line.function, line.file) == (rclpy_line.function, rclpy_line.file) == \
        ("test_log_info_gives_the_record_rclpys_logger_gives", __file__)
    assert line.line == rclpy_line.line + 1
