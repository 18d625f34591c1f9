"""A person at teleop_twist_keyboard, for the teleop test: a process of its own that publishes
geometry_msgs/Twist on cmd_vel the way that tool does (a key's fixed speed and turn rate, sent at
the keyboard's repeat rate while a key is held, nothing while none is), choosing keys by what a
person sees: the ball's bearing from the robot.

In each episode (from its START on lfd/episode) the person waits a reaction time, then holds
i (forward), u/o (forward and turn) or j/l (turn in place), and, in episodes with an even id,
lets go of the keys for a while halfway (the base's watchdog stops the robot). Arguments:
--speed, --turn (teleop_twist_keyboard's speed and turn, after pressing q a few times),
--rate (key repeats per second), --reaction (s).
"""

from __future__ import annotations

import argparse
import math
import time

import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from lfd_learner.geometry import yaw_from_quaternion
from lfd_learner.nodes import EVENT_QOS
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from lfd_msgs.msg import EpisodeEvent

PAUSE = (1.0, 1.6)  # s into an even episode: no key pressed


class Person(Node):
    def __init__(self, speed: float, turn: float, rate: float, reaction: float) -> None:
        super().__init__("teleop_twist_keyboard")
        self.speed, self.turn, self.reaction = speed, turn, reaction
        self.publisher = self.create_publisher(Twist, "cmd_vel", 10)
        self.create_subscription(EpisodeEvent, "lfd/episode", self._on_episode, EVENT_QOS)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)
        self.create_subscription(PoseStamped, "ball", self._on_ball, 10)
        self.robot: tuple[float, float, float] | None = None
        self.ball: tuple[float, float] | None = None
        self.episode: tuple[int, float] | None = None  # id, when its START was seen
        self.create_timer(1.0 / rate, self._on_key_repeat)

    def _on_episode(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.START:
            self.episode = (msg.episode_id, time.monotonic())
        elif self.episode and self.episode[0] == msg.episode_id:
            self.episode = None
            self.publisher.publish(Twist())  # k: stop

    def _on_odom(self, msg: Odometry) -> None:
        q = msg.pose.pose.orientation
        self.robot = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                      yaw_from_quaternion(q.x, q.y, q.z, q.w))

    def _on_ball(self, msg: PoseStamped) -> None:
        self.ball = (msg.pose.position.x, msg.pose.position.y)

    def _on_key_repeat(self) -> None:
        if self.episode is None or self.robot is None or self.ball is None:
            return
        episode_id, started = self.episode
        elapsed = time.monotonic() - started
        if elapsed < self.reaction or (episode_id % 2 == 0 and PAUSE[0] <= elapsed < PAUSE[1]):
            return  # no key held
        x, y, theta = self.robot
        bearing = math.atan2(self.ball[1] - y, self.ball[0] - x) - theta
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        forward, turn = (1, 0) if abs(bearing) < 0.15 else (1, 1) if abs(bearing) < 0.7 else (0, 1)
        twist = Twist()
        twist.linear.x = self.speed * forward
        twist.angular.z = self.turn * turn * math.copysign(1.0, bearing)
        self.publisher.publish(twist)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--turn", type=float, default=2.0)
    parser.add_argument("--rate", type=float, default=12.0)
    parser.add_argument("--reaction", type=float, default=0.4)
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=ros_args)
    node = Person(args.speed, args.turn, args.rate, args.reaction)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
