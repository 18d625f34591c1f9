"""The automated critic's prediction of a repeat (lfd_critic/auto_critic.py, Prediction): what the
learner would do from the same initial condition after a critique, found by applying the
critique to a copy of the learner made from its memory and running the episode headless.

The memory comes from a callable: the headless graph's own, or, next to the ROS graph, the
learner's memory file, which the learner writes before it answers a critique; with the same
memory and parameters both give the same prediction, so the graph's run and the headless one
stay the same.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange
from lfd_learner.learner import Learner
from lfd_learner.memory import Memory
from lfd_sim.world import Outcome

from lfd_experiment.headless import HeadlessGraph


class RepeatPrediction:
    def __init__(self, parameters: Path, memory: Callable[[], Memory]) -> None:
        self._graph = HeadlessGraph(parameters)
        self._memory = memory

    def __call__(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> tuple[Outcome, float]:
        graph = self._graph
        graph.learner = Learner(self._memory(), graph.learner.settings)
        graph.learner.add_trace(record.episode_id, record.decisions, record.end_ns)
        graph.critique(record, ranges)
        repeat = graph.record(graph.run_episode("critique", record.initial))
        return repeat.outcome, repeat.duration
