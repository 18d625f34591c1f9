"""The scene for a 3D view (Foxglove's 3D panel, RViz), as plain shapes in the odometry frame:
the world's bounds, the robot's and the ball's trails, the robot's heading, the interception
circle around the ball, and the last critiqued episode's path in the colours of its labels (as
plot.py draws it: green good, red bad, blue not critiqued). scene_node.py publishes them as a
visualization_msgs/MarkerArray; this module imports no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from lfd_sim.world import Bounds
from matplotlib.colors import to_rgba

from lfd_critic.episode import EpisodeRecord
from lfd_critic.plot import BALL, BOUNDS, INTERCEPTION, NOT_CRITIQUED, step_colours

Point = tuple[float, float]
Colour = tuple[float, float, float, float]  # r, g, b, a in [0, 1]
CIRCLE_POINTS = 48


@dataclass(frozen=True)
class Shape:
    """One marker: a strip of points (a polyline), a list of segments (pairs of points, each
    pair with its colour), or an arrow from its first point to its second."""

    ns: str
    kind: str  # "strip", "segments" or "arrow"
    points: tuple[Point, ...]
    colours: tuple[Colour, ...]  # one for the whole shape, or one per point
    width: float  # m


def colour(name: str, alpha: float = 1.0) -> Colour:
    """The colour of a matplotlib name or hex string, at float32 (std_msgs/ColorRGBA's) precision."""
    r, g, b, _ = to_rgba(name)
    f32 = np.float32
    return float(f32(r)), float(f32(g)), float(f32(b)), float(f32(alpha))


def bounds_shape(bounds: Bounds) -> Shape:
    corners = ((bounds.x_min, bounds.y_min), (bounds.x_max, bounds.y_min), (bounds.x_max, bounds.y_max),
               (bounds.x_min, bounds.y_max), (bounds.x_min, bounds.y_min))
    return Shape("bounds", "strip", corners, (colour(BOUNDS),), 0.03)


def circle_shape(centre: Point, radius: float) -> Shape:
    points = tuple((centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a))
                   for a in np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS + 1))
    return Shape("interception", "strip", points, (colour(INTERCEPTION),), 0.02)


def trail_shape(ns: str, points: Sequence[Point], hex_colour: str) -> Shape:
    return Shape(ns, "strip", tuple(points), (colour(hex_colour),), 0.04)


def heading_shape(x: float, y: float, theta: float, length: float = 0.4) -> Shape:
    tip = (x + length * math.cos(theta), y + length * math.sin(theta))
    return Shape("robot_heading", "arrow", ((x, y), tip), (colour(NOT_CRITIQUED),), 0.06)


def critique_shape(record: EpisodeRecord, labels: np.ndarray) -> Shape:
    """The episode's robot path, segment k (state k to k + 1) in the colour of decision k's label."""
    robot = record.robot[:, :2]
    points, colours = [], []
    for k, hex_colour in enumerate(step_colours(record, labels)):
        points += [tuple(robot[k]), tuple(robot[k + 1])]
        colours += [colour(hex_colour)] * 2
    return Shape("critique", "segments", tuple(points), tuple(colours), 0.06)


def scene(bounds: Bounds, success_distance: float, robot_trail: Sequence[tuple[float, float, float]],
          ball_trail: Sequence[Point],
          critiqued: tuple[EpisodeRecord, np.ndarray] | None = None) -> list[Shape]:
    """Every shape of the scene; trails and the circle only once something was seen."""
    shapes = [bounds_shape(bounds)]
    if robot_trail:
        shapes.append(trail_shape("robot_trail", [(x, y) for x, y, _ in robot_trail], NOT_CRITIQUED))
        shapes.append(heading_shape(*robot_trail[-1]))
    if ball_trail:
        shapes.append(trail_shape("ball_trail", ball_trail, BALL))
        shapes.append(circle_shape(ball_trail[-1], success_distance))
    if critiqued is not None and critiqued[0].steps:
        shapes.append(critique_shape(*critiqued))
    return shapes

