"""The scene's shapes (lfd_critic/scene.py), no ROS: what the MarkerArray on lfd/scene draws."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from lfd_critic.episode import EpisodeRecord
from lfd_critic.plot import BAD, GOOD, NOT_CRITIQUED
from lfd_critic.scene import colour, scene
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_sim.world import Bounds, InitialCondition, Outcome

BOUNDS = Bounds(0.0, 5.0, -5.0, 5.0)


def record(steps: int) -> EpisodeRecord:
    stamps = [10**9 + k * 40_000_000 for k in range(steps + 1)]
    return EpisodeRecord(7, "critique", InitialCondition(2.0, 1.0, -0.5, 0.0), Outcome.TIMEOUT, stamps[0],
                         stamps[-1], steps, np.array(stamps),
                         np.array([[0.1 * k, 0.0, 0.0] for k in range(steps + 1)]),
                         np.array([[2.0, 1.0 - 0.1 * k] for k in range(steps + 1)]),
                         tuple(Step(stamps[k], k, np.zeros(6), Command(0.1, 0.0), (k,), (0.1,))
                               for k in range(steps)))


def test_before_anything_is_seen_only_the_bounds() -> None:
    (bounds,) = scene(BOUNDS, 0.3, [], [])
    assert bounds.ns == "bounds" and bounds.kind == "strip"
    assert bounds.points == ((0, -5), (5, -5), (5, 5), (0, 5), (0, -5))


def test_trails_heading_and_the_interception_circle() -> None:
    shapes = {s.ns: s for s in scene(BOUNDS, 0.3, [(0.0, 0.0, 0.0), (0.5, 0.1, math.pi / 2)],
                                     [(3.0, 1.0), (2.8, 1.1)])}
    assert set(shapes) == {"bounds", "robot_trail", "robot_heading", "ball_trail", "interception"}
    assert shapes["robot_trail"].points == ((0.0, 0.0), (0.5, 0.1))
    start, tip = shapes["robot_heading"].points
    assert start == (0.5, 0.1) and math.isclose(tip[0], 0.5, abs_tol=1e-12) and math.isclose(tip[1], 0.5)
    circle = np.array(shapes["interception"].points)
    assert np.allclose(np.hypot(circle[:, 0] - 2.8, circle[:, 1] - 1.1), 0.3)
    assert np.allclose(circle[0], circle[-1])  # closed


def test_the_critiqued_path_is_coloured_per_segment_by_its_label() -> None:
    labels = np.array([0.0, 0.0, 1.0, math.nan])
    shapes = {s.ns: s for s in scene(BOUNDS, 0.3, [], [], (record(4), labels))}
    critique = shapes["critique"]
    assert critique.kind == "segments" and len(critique.points) == 8  # 4 segments, 2 points each
    assert critique.points[2:4] == ((0.1, 0.0), (0.2, 0.0))
    assert critique.colours == tuple(colour(c) for c in (BAD, BAD, BAD, BAD, GOOD, GOOD,
                                                         NOT_CRITIQUED, NOT_CRITIQUED))


def test_the_foxglove_layout_shows_the_scene_and_plots_v_and_omega() -> None:
    """config/foxglove_layout.json: a 3D panel on lfd/scene in the odom frame, plots of v and omega
    from the graph's own topics (odom, and cmd_vel as Twist or TwistStamped), every panel placed."""
    layout = json.loads((Path(__file__).resolve().parents[1] / "config" / "foxglove_layout.json").read_text())
    panels = layout["configById"]

    def placed(node: object) -> set[str]:
        return {node} if isinstance(node, str) else placed(node["first"]) | placed(node["second"])

    assert placed(layout["layout"]) == set(panels)
    (three_d,) = [config for name, config in panels.items() if name.startswith("3D!")]
    assert three_d["topics"] == {"/lfd/scene": {"visible": True}} and three_d["followTf"] == "odom"
    plots = {config["title"]: [path["value"] for path in config["paths"]]
             for name, config in panels.items() if name.startswith("Plot!")}
    assert plots == {
        "v (m/s)": ["/odom.twist.twist.linear.x", "/cmd_vel.linear.x", "/cmd_vel.twist.linear.x"],
        "omega (rad/s)": ["/odom.twist.twist.angular.z", "/cmd_vel.angular.z", "/cmd_vel.twist.angular.z"],
    }
