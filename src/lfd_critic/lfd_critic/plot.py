"""An episode drawn for the teacher to critique, like the paper's Fig. 6.

The robot's and the ball's paths with arrow heads in the direction of travel, a tick every
tick_period seconds labelled with the time (the times a critique range is given in), the
interception circle (success_distance) around the ball's last position, where the robot met it
on a success, and the world's bounds. The robot's path is coloured step by step with the
critique it got so far: the segment from state k to state k + 1 is the motion after decision k,
and shows that decision's label (good, bad, not critiqued). Drawn with matplotlib's Agg canvas,
without pyplot, so nothing depends on a display or on global state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lfd_sim.world import Bounds
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from lfd_critic.episode import EpisodeRecord

NOT_CRITIQUED = "#1f77b4"  # blue
GOOD = "#2ca02c"  # green
BAD = "#d62728"  # red
BALL = "#ff7f0e"  # orange
INTERCEPTION = "#9467bd"  # purple
BOUNDS = "#000000"
AXES_RECT = (0.07, 0.08, 0.66, 0.84)  # left, bottom, width, height in the figure; the legend is right of it
_MARGIN = 0.4  # m of view around the paths
_BOUNDS_MARGIN = 0.15  # m of view beyond the bounds
_LABEL_SPACING = 0.025  # of the view's size: closer time labels would overlap


@dataclass(frozen=True)
class PlotStyle:
    tick_period: float = 0.2  # s between labelled time ticks
    size: tuple[float, float] = (10.0, 7.5)  # inches
    dpi: int = 100


def step_colours(record: EpisodeRecord, labels: np.ndarray) -> list[str]:
    """The colour of each motion segment k (state k to k + 1): its decision's label; g = 1 good,
    g < 1 bad (the memory update penalises it), NaN or no decision: not critiqued."""
    by_stamp = {step.stamp_ns: float(g) for step, g in zip(record.decisions, labels, strict=True)}
    colours = []
    for stamp in record.stamps_ns[:-1]:
        g = by_stamp.get(int(stamp), math.nan)
        colours.append(NOT_CRITIQUED if math.isnan(g) else GOOD if g >= 1.0 else BAD)
    return colours


def episode_figure(record: EpisodeRecord, labels: np.ndarray, bounds: Bounds, success_distance: float,
                   style: PlotStyle | None = None) -> Figure:
    """The drawing of an episode; labels: one per decision (NaN: not critiqued)."""
    style = style or PlotStyle()
    if style.tick_period <= 0.0:
        raise ValueError(f"tick_period must be > 0, got {style.tick_period}")
    figure = Figure(figsize=style.size, dpi=style.dpi)
    FigureCanvasAgg(figure)
    axes = figure.add_axes(AXES_RECT)
    robot, ball = record.robot[:, :2], record.ball
    colours = step_colours(record, labels)

    axes.add_patch(Rectangle((bounds.x_min, bounds.y_min), bounds.x_max - bounds.x_min,
                             bounds.y_max - bounds.y_min, fill=False, edgecolor=BOUNDS, linewidth=1.5))
    meet = ball[-1]
    axes.add_patch(Circle(meet, success_distance, fill=False, edgecolor=INTERCEPTION, linewidth=1.5,
                          linestyle="--"))
    axes.plot(ball[:, 0], ball[:, 1], color=BALL, linewidth=2.0, marker=".", markersize=3)
    axes.add_collection(LineCollection(list(np.stack([robot[:-1], robot[1:]], axis=1)), colors=colours,
                                       linewidths=2.5))
    axes.scatter(robot[:-1, 0], robot[:-1, 1], c=colours, s=6, zorder=3)
    _arrows(axes, ball, [BALL] * (len(ball) - 1))
    _arrows(axes, robot, colours)
    span = _view(axes, np.vstack([robot, ball, meet - success_distance, meet + success_distance]), bounds)
    _ticks(axes, record, robot, style.tick_period, span * _LABEL_SPACING, fontsize=7, colour="black")
    _ticks(axes, record, ball, style.tick_period, span * _LABEL_SPACING, fontsize=6, colour="dimgray")
    axes.set_aspect("equal", adjustable="box")
    axes.grid(True, color="#e0e0e0", linewidth=0.5)
    axes.set_axisbelow(True)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    initial = record.initial
    condition = f", {initial.set}/{initial.index}" if initial.set else ""
    axes.set_title(f"episode {record.episode_id} ({record.phase}{condition}): "
                   f"{record.outcome.name.lower().replace('_', ' ')} after {record.duration:.2f} s")
    figure.legend(handles=_legend(success_distance), loc="upper left", bbox_to_anchor=(0.75, 0.92),
                  fontsize=9, frameon=False)
    return figure


def draw_episode(record: EpisodeRecord, labels: np.ndarray, bounds: Bounds, success_distance: float,
                 path: Path, style: PlotStyle | None = None) -> Path:
    """The drawing of an episode saved as a PNG; returns the path."""
    figure = episode_figure(record, labels, bounds, success_distance, style)
    figure.savefig(path, format="png", dpi=figure.dpi)
    return Path(path)


def _arrows(axes: Axes, points: np.ndarray, colours: list[str]) -> None:
    """Arrow heads along a path: about eight, at segments that move, and one at the end."""
    moves = np.flatnonzero(np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6)
    if len(moves) == 0:
        return
    chosen = set(moves[:: max(1, len(moves) // 8)].tolist()) | {int(moves[-1])}
    for k in sorted(chosen):
        axes.annotate("", xy=points[k + 1], xytext=points[k],
                      arrowprops={"arrowstyle": "-|>", "color": colours[k], "linewidth": 0,
                                  "mutation_scale": 14, "shrinkA": 0, "shrinkB": 0})


def _ticks(axes: Axes, record: EpisodeRecord, points: np.ndarray, period: float, spacing: float,
           fontsize: float, colour: str) -> None:
    """A tick mark at the state nearest each multiple of the period, labelled with its time
    unless that is within spacing (m) of the last label (a robot that hardly moves)."""
    times = record.times
    count = math.floor(record.duration / period + 1e-9)
    labelled: np.ndarray | None = None
    for n in range(count + 1):
        k = int(np.argmin(np.abs(times - n * period)))
        axes.plot(*points[k], marker="o", markersize=4, markerfacecolor="white", markeredgecolor=colour,
                  markeredgewidth=0.8, zorder=4)
        if labelled is None or np.linalg.norm(points[k] - labelled) >= spacing:
            labelled = points[k]
            axes.annotate(f"{n * period:g}", points[k], xytext=(4, 3), textcoords="offset points",
                          fontsize=fontsize, color=colour, zorder=5)


def _view(axes: Axes, points: np.ndarray, bounds: Bounds) -> float:
    """Limits around the paths, reaching out to the bounds nearby but not far beyond them; the
    larger of the view's width and height."""
    low, high = points.min(axis=0) - _MARGIN, points.max(axis=0) + _MARGIN
    world_low = np.array([bounds.x_min, bounds.y_min]) - _BOUNDS_MARGIN
    world_high = np.array([bounds.x_max, bounds.y_max]) + _BOUNDS_MARGIN
    low = np.maximum(low, np.minimum(world_low, points.min(axis=0)))
    high = np.minimum(high, np.maximum(world_high, points.max(axis=0)))
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[1], high[1])
    return float(max(high - low))


def _legend(success_distance: float) -> list[Line2D]:
    def line(colour: str, label: str, **style: Any) -> Line2D:
        return Line2D([], [], color=colour, label=label, **style)

    return [
        line(NOT_CRITIQUED, "robot, not critiqued", linewidth=2.5),
        line(GOOD, "robot, critiqued good", linewidth=2.5),
        line(BAD, "robot, critiqued bad", linewidth=2.5),
        line(BALL, "ball", linewidth=2.0),
        line(INTERCEPTION, f"interception distance ({success_distance:g} m)", linestyle="--"),
        line(BOUNDS, "world bounds", linewidth=1.5),
        line("black", "time (s from start)", linestyle="none", marker="o", markerfacecolor="white",
             markersize=4),
    ]
