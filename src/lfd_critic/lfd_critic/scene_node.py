"""The scene node: what happens, as a visualization_msgs/MarkerArray on `lfd/scene` for
Foxglove's 3D panel or RViz (config/foxglove_layout.json shows it), and so in every bag.

    ros2 run lfd_critic scene --ros-args --params-file config/lfd.yaml

Markers (scene.py), in the odometry frame: namespaces bounds, robot_trail, robot_heading,
ball_trail, interception (the success circle around the ball) and critique (the last critiqued
episode's path, green good, red bad, blue not critiqued). Trails are the odometry and ball
poses of the current episode (from its START on lfd/episode), or the last trail_length of them
outside episodes (a real base). A critique published on lfd/critique is drawn from the critic's
~/get_episode. The array is published publish_rate times a second while something changed.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from lfd_learner.messages import to_time
from lfd_learner.nodes import EVENT_QOS, SCENE_QOS, VIEW_QOS, spin
from lfd_learner.parameter_file import installed_config, node_parameters
from lfd_learner.parameters import declare, path_parameter
from lfd_learner.serialized import ball_from_data, odometry_from_data
from lfd_sim.world import WorldConfig
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from lfd_critic.episode import EpisodeRecord
from lfd_critic.messages import record_from_response
from lfd_critic.scene import Shape, scene
from lfd_msgs.msg import Critique, EpisodeEvent
from lfd_msgs.srv import GetEpisode

_KINDS = {"strip": Marker.LINE_STRIP, "segments": Marker.LINE_LIST, "arrow": Marker.ARROW}


def marker(shape: Shape, marker_id: int, frame_id: str, stamp_ns: int) -> Marker:
    msg = Marker(ns=shape.ns, id=marker_id, type=_KINDS[shape.kind], action=Marker.ADD)
    msg.header.frame_id = frame_id
    msg.header.stamp = to_time(stamp_ns)
    msg.pose.orientation.w = 1.0
    msg.points = [Point(x=float(x), y=float(y)) for x, y in shape.points]
    if shape.kind == "arrow":  # shaft diameter, head diameter, head length
        msg.scale.x, msg.scale.y, msg.scale.z = shape.width, 2.0 * shape.width, 2.0 * shape.width
    else:
        msg.scale.x = shape.width
    r, g, b, a = shape.colours[0]
    msg.color = ColorRGBA(r=r, g=g, b=b, a=a)
    if len(shape.colours) > 1:
        msg.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in shape.colours]
    return msg


class SceneNode(Node):
    def __init__(self) -> None:
        super().__init__("scene")
        declare(self, "world_parameters", str(installed_config("lfd.yaml")),
                "the parameter file the world (bounds) is read from")
        world_file = path_parameter(self, "world_parameters")
        world = WorldConfig.from_parameters(node_parameters(world_file, "simulator"))
        self.bounds, self.success_distance = world.bounds, world.success_distance
        trail_length = declare(self, "trail_length", 500, "poses in each trail", at_least=1)
        rate = declare(self, "publish_rate", 10.0, "scenes per second (Hz)", above=0.0)
        critic = declare(self, "critic", "/critic", "the critic node's name").rstrip("/")

        self.robot: deque[tuple[float, float, float]] = deque(maxlen=trail_length)
        self.ball: deque[tuple[float, float]] = deque(maxlen=trail_length)
        self.frame_id = "odom"
        self.stamp_ns = 0
        self.critiqued: tuple[EpisodeRecord, np.ndarray] | None = None
        self.changed = True
        self.publisher = self.create_publisher(MarkerArray, "lfd/scene", SCENE_QOS)
        self.get_episode = self.create_client(GetEpisode, f"{critic}/get_episode")
        self.create_subscription(Odometry, "odom", self._on_odometry, VIEW_QOS, raw=True)
        self.create_subscription(PoseStamped, "ball", self._on_ball, VIEW_QOS, raw=True)
        self.create_subscription(EpisodeEvent, "lfd/episode", self._on_episode, EVENT_QOS)
        self.create_subscription(Critique, "lfd/critique", self._on_critique, EVENT_QOS)
        # On the steady clock: sim time stands still between lockstep episodes.
        self.create_timer(1.0 / rate, self._publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_odometry(self, data: bytes) -> None:
        odometry = odometry_from_data(data)
        self.robot.append((odometry.pose.x, odometry.pose.y, odometry.pose.theta))
        self.frame_id, self.stamp_ns, self.changed = odometry.frame_id, odometry.stamp_ns, True

    def _on_ball(self, data: bytes) -> None:
        ball = ball_from_data(data)
        if ball.frame_id == self.frame_id:  # a ball in the robot's frame moves with it: not a trail
            self.ball.append((ball.x, ball.y))
            self.changed = True

    def _on_episode(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.START:
            self.robot.clear()
            self.ball.clear()

    def _on_critique(self, msg: Critique) -> None:
        if not self.get_episode.service_is_ready():
            self.get_logger().warning(f"critique of episode {msg.episode_id}: no critic answers "
                                      f"{self.get_episode.srv_name}, not drawn", throttle_duration_sec=5.0)
            return
        future = self.get_episode.call_async(GetEpisode.Request(episode_id=msg.episode_id))
        future.add_done_callback(self._on_episode_answer)

    def _on_episode_answer(self, future: Future) -> None:
        response = future.result()
        if not response.success:
            self.get_logger().warning(f"the critiqued episode is not drawn: {response.message}")
            return
        self.critiqued = (record_from_response(response), np.array(response.g, dtype=np.float64))
        self.changed = True

    def _publish(self) -> None:
        if not self.changed:
            return
        self.changed = False
        shapes = scene(self.bounds, self.success_distance, list(self.robot), list(self.ball), self.critiqued)
        # One id per namespace; DELETEALL first, so that a shape gone from the scene goes from the view.
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame_id
        self.publisher.publish(MarkerArray(markers=[clear, *(marker(shape, 0, self.frame_id, self.stamp_ns)
                                                            for shape in shapes)]))


def main(args: list[str] | None = None) -> None:
    # rclpy's own executor: it completes the get_episode futures (a view needs no events executor).
    spin(SceneNode, args, SingleThreadedExecutor)


if __name__ == "__main__":
    main()
