"""The drawing of an episode (lfd_critic/plot.py), checked in the PNG's pixels: the paths are
where the axes transform puts them, and each step has the colour of its critique."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from critic_records import WORLD, straight_record
from lfd_critic.plot import BAD, BALL, GOOD, INTERCEPTION, NOT_CRITIQUED, draw_episode, episode_figure
from matplotlib.colors import to_rgb

RECORD = straight_record(steps=50)  # robot (0.5, 0.5) -> (3, 2), ball (4, -1) -> (3.2, 1.6)


def render(labels: np.ndarray, path: Path) -> tuple[np.ndarray, object]:
    """The PNG's RGB pixels, and the figure's axes as drawn (whose transform maps metres to pixels)."""
    figure = episode_figure(RECORD, labels, WORLD.bounds, WORLD.success_distance)
    figure.savefig(path, format="png", dpi=figure.dpi)  # what draw_episode does
    image = matplotlib.image.imread(path)[:, :, :3]
    (axes,) = figure.axes
    assert image.shape[:2] == (round(figure.bbox.height), round(figure.bbox.width))
    return image, axes


def pixel(axes: object, image: np.ndarray, point: np.ndarray) -> tuple[int, int]:
    """(row, column) of a point in metres: display y runs up from the bottom, rows down."""
    x, y = axes.transData.transform(point)
    return int(image.shape[0] - y), int(x)


def has_colour(image: np.ndarray, row: int, column: int, colour: str, radius: int = 2) -> bool:
    patch = image[row - radius:row + radius + 1, column - radius:column + radius + 1]
    return bool((np.linalg.norm(patch - np.array(to_rgb(colour)), axis=2) < 0.12).any())


def coloured(image: np.ndarray, colour: str) -> np.ndarray:
    """(row, column) of every pixel of that colour."""
    return np.argwhere(np.linalg.norm(image - np.array(to_rgb(colour)), axis=2) < 0.12)


def midpoints(points: np.ndarray, steps: range) -> list[np.ndarray]:
    """Points halfway along the segments of those steps (away from the tick marks at their ends)."""
    return [(points[k] + points[k + 1]) / 2 for k in steps]


def distance_to_segment(pixels: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    t = np.clip(((pixels - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(pixels - (a + t[:, None] * (b - a)), axis=1)


def test_the_paths_are_drawn_where_they_are(tmp_path: Path) -> None:
    image, axes = render(np.full(50, np.nan), tmp_path / "episode.png")
    for points, colour in ((RECORD.robot[:, :2], NOT_CRITIQUED), (RECORD.ball, BALL)):
        on_path = [has_colour(image, *pixel(axes, image, p), colour) for p in midpoints(points, range(50))]
        assert sum(on_path) >= 45, f"{colour}: found on {sum(on_path)} of 50 segments"
        box = axes.get_window_extent()  # the legend, with its samples of each colour, is outside
        inside = [(r, c) for r, c in coloured(image, colour)
                  if box.x0 < c < box.x1 and box.y0 < image.shape[0] - r < box.y1]
        assert len(inside) > 200
        ends = [np.array(pixel(axes, image, p), dtype=float) for p in (points[0], points[-1])]
        off = distance_to_segment(np.array(inside, dtype=float), *ends)
        assert off.max() < 10.0, f"{colour} drawn {off.max():.0f} px away from its path"
    centre = pixel(axes, image, RECORD.ball[-1] + np.array([WORLD.success_distance, 0.0]))
    assert has_colour(image, *centre, INTERCEPTION)  # the circle around where the ball ended


def test_each_step_has_the_colour_of_its_critique(tmp_path: Path) -> None:
    labels = np.full(50, np.nan)
    labels[10:30] = 0.0
    labels[30:40] = 1.0
    image, axes = render(labels, tmp_path / "critiqued.png")
    robot = RECORD.robot[:, :2]
    for steps, colour, others in ((range(10, 30), BAD, (GOOD, NOT_CRITIQUED)),
                                  (range(30, 40), GOOD, (BAD, NOT_CRITIQUED)),
                                  (range(0, 10), NOT_CRITIQUED, (BAD, GOOD)),
                                  (range(41, 50), NOT_CRITIQUED, (BAD, GOOD))):
        for point in midpoints(robot, steps):
            where = pixel(axes, image, point)
            assert has_colour(image, *where, colour), f"step near {point} is not {colour}"
            assert not any(has_colour(image, *where, other, radius=1) for other in others)


def test_draw_episode_writes_a_png_with_the_episode_in_the_title(tmp_path: Path) -> None:
    path = draw_episode(RECORD, np.full(50, np.nan), WORLD.bounds, WORLD.success_distance, tmp_path / "e.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    figure = episode_figure(RECORD, np.full(50, np.nan), WORLD.bounds, WORLD.success_distance)
    assert figure.axes[0].get_title() == "episode 12 (critique, critiq/4): success after 2.00 s"
    ticks = [t.get_text() for t in figure.axes[0].texts if t.get_text()]  # the arrows have none
    assert ticks[:11] == ["0", "0.2", "0.4", "0.6", "0.8", "1", "1.2", "1.4", "1.6", "1.8", "2"]


def test_labels_must_match_the_decisions() -> None:
    with pytest.raises(ValueError):
        episode_figure(RECORD, np.full(49, np.nan), WORLD.bounds, WORLD.success_distance)
