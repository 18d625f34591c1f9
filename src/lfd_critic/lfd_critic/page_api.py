"""What the critique page (page_node.py) and its server exchange, as plain data: the requests
the page sends, checked before anything reaches the graph, and the episodes as JSON.

A critique request is a JSON object
    {"episode_id": 12, "source": "human", "ranges": [{"start": 0.8, "end": 1.9, "g": 0}, ...]}
with 1 to MAX_RANGES ranges, each start and end in seconds from the episode's start and a label
g in [0, 1] (0 bad, 1 good, values between grade). What is malformed here (not JSON, a missing
field, a string where a number goes, a non-finite number) is refused with a one-line message
naming the field; whether the ranges fit the episode is the critic's to say (ranges.py), so the
page gives exactly the refusals `teach critique` gives.

The range object is the place of the operator of issue 11 ("operator": name, "strength"):
parse_range reads the fields of one range, and the page's form (web/app.js, RANGE_FIELDS) the
inputs, so adding one field to each is all it takes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from lfd_learner.operators import Advice, OperatorError
from lfd_sim.world import Bounds, EpisodeInfo

from lfd_critic.episode import EpisodeRecord
from lfd_critic.errors import LfdCriticError
from lfd_critic.ranges import CritiqueRange

MAX_RANGES = 100
MAX_SOURCE = 64  # characters
MAX_BODY = 64 * 1024  # bytes of a request


class PageRequestError(LfdCriticError, ValueError):
    """A request of the page that cannot be taken; the message says why, in one line."""


@dataclass(frozen=True)
class CritiqueRequest:
    episode_id: int
    source: str
    ranges: tuple[CritiqueRange, ...]


def _object(text: str | bytes) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except (ValueError, UnicodeDecodeError) as error:
        raise PageRequestError(f"the request is not JSON: {error}") from None
    if not isinstance(value, dict):
        raise PageRequestError("the request must be a JSON object")
    return value


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PageRequestError(f"{name} must be a number, got {json.dumps(value)}")
    if not math.isfinite(value):
        raise PageRequestError(f"{name} must be finite, got {value}")
    return float(value)


def episode_id_of(value: Any) -> int:
    """An episode id: a whole number >= 1 (a string of digits, as in a URL, too)."""
    if isinstance(value, str) and value.isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value < 2**32:
        raise PageRequestError(f"episode_id must be a whole number >= 1, got {json.dumps(value)}")
    return value


def parse_range(value: Any, number: int) -> CritiqueRange:
    """One range of a critique request (number counts from 1, for the message)."""
    if not isinstance(value, dict):
        raise PageRequestError(f"range {number} must be an object with start, end and g")
    fields = {}
    for name in ("start", "end", "g"):
        if name not in value:
            raise PageRequestError(f"range {number} has no {name}")
        fields[name] = _number(value[name], f"range {number}: {name}")
    if not 0.0 <= fields["g"] <= 1.0:
        raise PageRequestError(f"range {number}: g must be in [0, 1] (0 bad, 1 good), got {fields['g']:g}")
    name = value.get("operator", "")
    if not isinstance(name, str):
        raise PageRequestError(f"range {number}: operator must be a name, got {json.dumps(name)}")
    advice = None
    if name:
        try:
            advice = Advice.of(name, _number(value.get("strength"), f"range {number}: strength"))
        except OperatorError as error:
            raise PageRequestError(f"range {number}: {error}") from None
    return CritiqueRange(fields["start"], fields["end"], fields["g"], advice)


def parse_critique(text: str | bytes) -> CritiqueRequest:
    """The critique request in a request body.

    Raises:
        PageRequestError: it is malformed (module docstring).
    """
    body = _object(text)
    episode_id = episode_id_of(body.get("episode_id"))
    source = body.get("source", "human")
    if not isinstance(source, str) or not 0 < len(source) <= MAX_SOURCE:
        raise PageRequestError(f"source must be a name of 1 to {MAX_SOURCE} characters")
    ranges = body.get("ranges")
    if not isinstance(ranges, list) or not 1 <= len(ranges) <= MAX_RANGES:
        raise PageRequestError(f"ranges must be a list of 1 to {MAX_RANGES} ranges")
    return CritiqueRequest(episode_id, source,
                           tuple(parse_range(r, i) for i, r in enumerate(ranges, start=1)))


def parse_switch(text: str | bytes, name: str) -> bool:
    """{name: true|false} (enable the learner, start a demonstration)."""
    value = _object(text).get(name)
    if not isinstance(value, bool):
        raise PageRequestError(f"{name} must be true or false, got {json.dumps(value)}")
    return value


# Episodes as JSON -------------------------------------------------------------------------


def episode_summary(info: EpisodeInfo) -> dict[str, Any]:
    """One line of the page's list of episodes."""
    initial = info.initial
    return {
        "id": info.episode_id,
        "phase": info.phase,
        "condition": f"{initial.set}/{initial.index}" if initial.set else "given",
        "outcome": "running" if info.end_ns is None else info.outcome.name.lower(),
        "duration": None if info.end_ns is None else (info.end_ns - info.start_ns) / 1e9,
        "steps": info.steps,
    }


def _rounded(array: np.ndarray) -> list:
    return np.round(array, 4).tolist()


def episode_json(record: EpisodeRecord, labels: np.ndarray, bounds: Bounds,
                 success_distance: float) -> dict[str, Any]:
    """An episode for drawing: per state its time, the robot's pose and the ball's position;
    per decision its time and latest label (None: never critiqued); the world around it."""
    info = EpisodeInfo(record.episode_id, record.phase, record.initial, record.start_ns, record.end_ns,
                       record.outcome, record.steps)
    return {
        **episode_summary(info),
        "times": _rounded(record.times),
        "robot": _rounded(record.robot),
        "ball": _rounded(record.ball),
        "decision_times": [round((step.stamp_ns - record.start_ns) / 1e9, 6) for step in record.decisions],
        "labels": [None if math.isnan(g) else float(g) for g in labels],
        "bounds": {"x_min": bounds.x_min, "x_max": bounds.x_max, "y_min": bounds.y_min,
                   "y_max": bounds.y_max},
        "success_distance": success_distance,
    }
