"""The critique page's requests and answers as plain data (lfd_critic/page_api.py), no server."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from lfd_critic.episode import EpisodeRecord
from lfd_critic.page_api import (
    PageRequestError,
    episode_id_of,
    episode_json,
    episode_summary,
    parse_critique,
    parse_switch,
)
from lfd_critic.ranges import CritiqueRange
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_sim.world import Bounds, EpisodeInfo, InitialCondition, Outcome

DT_NS = 40_000_000


def test_a_critique_request_gives_its_ranges() -> None:
    request = parse_critique(json.dumps({"episode_id": 12, "source": "human", "ranges": [
        {"start": 0.8, "end": 1.9, "g": 0}, {"start": 0, "end": 0.8, "g": 1.0}]}))
    assert request.episode_id == 12 and request.source == "human"
    assert request.ranges == (CritiqueRange(0.8, 1.9, 0.0), CritiqueRange(0.0, 0.8, 1.0))
    default = parse_critique(b'{"episode_id": 3, "ranges": [{"start": 0, "end": 1, "g": 0.5}]}')
    assert default.source == "human"


@pytest.mark.parametrize(("body", "message"), [
    ("{", "the request is not JSON"),
    ("[1]", "the request must be a JSON object"),
    ('{"ranges": []}', "episode_id must be a whole number >= 1, got null"),
    ('{"episode_id": 0, "ranges": []}', "episode_id must be a whole number >= 1, got 0"),
    ('{"episode_id": true, "ranges": []}', "episode_id must be a whole number >= 1, got true"),
    ('{"episode_id": 1.5, "ranges": []}', "episode_id must be a whole number >= 1, got 1.5"),
    ('{"episode_id": 1, "ranges": []}', "ranges must be a list of 1 to 100 ranges"),
    ('{"episode_id": 1, "ranges": {}}', "ranges must be a list of 1 to 100 ranges"),
    ('{"episode_id": 1, "ranges": [3]}', "range 1 must be an object with start, end and g"),
    ('{"episode_id": 1, "ranges": [{"start": 0, "g": 0}]}', "range 1 has no end"),
    ('{"episode_id": 1, "ranges": [{"start": "0.2", "end": 1, "g": 0}]}',
     'range 1: start must be a number, got "0.2"'),
    ('{"episode_id": 1, "ranges": [{"start": 0, "end": 1, "g": "bad"}]}',
     'range 1: g must be a number, got "bad"'),
    ('{"episode_id": 1, "ranges": [{"start": 0, "end": 1, "g": false}]}',
     "range 1: g must be a number, got false"),
    ('{"episode_id": 1, "ranges": [{"start": 0, "end": 1, "g": 0}, {"start": NaN, "end": 1, "g": 0}]}',
     "range 2: start must be finite, got nan"),
    ('{"episode_id": 1, "ranges": [{"start": 0, "end": Infinity, "g": 0}]}',
     "range 1: end must be finite, got inf"),
    ('{"episode_id": 1, "ranges": [{"start": 0, "end": 1, "g": 1.5}]}',
     "range 1: g must be in [0, 1] (0 bad, 1 good), got 1.5"),
    ('{"episode_id": 1, "source": "", "ranges": [{"start": 0, "end": 1, "g": 0}]}',
     "source must be a name of 1 to 64 characters"),
])
def test_a_malformed_critique_is_refused_with_its_reason(body: str, message: str) -> None:
    with pytest.raises(PageRequestError) as error:
        parse_critique(body)
    assert str(error.value).startswith(message)


def test_too_many_ranges_are_refused() -> None:
    ranges = [{"start": 0, "end": 1, "g": 0}] * 101
    with pytest.raises(PageRequestError, match="ranges must be a list of 1 to 100 ranges"):
        parse_critique(json.dumps({"episode_id": 1, "ranges": ranges}))


def test_switches_and_ids() -> None:
    assert parse_switch('{"enabled": false}', "enabled") is False
    assert parse_switch('{"start": true}', "start") is True
    with pytest.raises(PageRequestError, match='start must be true or false, got "yes"'):
        parse_switch('{"start": "yes"}', "start")
    assert episode_id_of("17") == 17
    with pytest.raises(PageRequestError, match='got "-1"'):
        episode_id_of("-1")


def test_an_episode_as_json_has_what_the_drawing_needs() -> None:
    start = 10**9
    steps = 3
    stamps = [start + k * DT_NS for k in range(steps + 1)]
    decisions = tuple(Step(stamps[k], k, np.zeros(6), Command(0.1, 0.0), (k, k), (0.1, 0.2))
                      for k in range(steps))
    initial = InitialCondition(2.0, 1.0, -0.5, 0.0, set="critiq", index=4)
    record = EpisodeRecord(7, "critique", initial, Outcome.SUCCESS, start, stamps[-1], steps,
                           np.array(stamps), np.array([[0.01 * k, 0.0, 0.1] for k in range(4)]),
                           np.array([[2.0 - 0.02 * k, 1.0] for k in range(4)]), decisions)
    document = episode_json(record, np.array([math.nan, 0.0, 1.0]), Bounds(0, 5, -5, 5), 0.3)
    assert document["id"] == 7 and document["outcome"] == "success" and document["condition"] == "critiq/4"
    assert document["duration"] == pytest.approx(0.12)
    assert document["times"] == [0.0, 0.04, 0.08, 0.12]
    assert document["decision_times"] == [0.0, 0.04, 0.08]
    assert document["labels"] == [None, 0.0, 1.0]
    assert document["robot"][1] == [0.01, 0.0, 0.1] and document["ball"][3] == [1.94, 1.0]
    assert document["bounds"] == {"x_min": 0, "x_max": 5, "y_min": -5, "y_max": 5}
    json.dumps(document)  # all of it is JSON

    running = episode_summary(EpisodeInfo(8, "test", InitialCondition(1, 1, 0, 0), start))
    assert running["outcome"] == "running" and running["duration"] is None and running["condition"] == "given"
