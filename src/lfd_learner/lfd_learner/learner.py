"""The learner of the paper with no transport: its memory M, the policy pi = NN(o, M) it drives
with, the traces of the episodes it drove, and the update M' = U(M, g) of a critique.

The learner node (learner_node.py) and the headless experiment both run this class, so that the
same episodes and critiques give the same memory whichever runs it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

from lfd_learner.controller import Controller, Step
from lfd_learner.critique_update import Change, CritiquedStep, CritiqueError, critique_update
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.inputs import Inputs
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import Memory
from lfd_learner.policy import NearestNeighbourPolicy

NOT_ENDED = "has not ended"  # the refusal of a critique of an episode whose END has not come


@dataclass
class Trace:
    """The steps the learner took in one episode, and the stamp of the episode's last state."""

    steps: list[Step] = field(default_factory=list)
    end_ns: int | None = None

    def critiquable(self) -> dict[int, Step]:
        """The steps a critique can label, by index: those before the last state."""
        return {step.index: step for step in self.steps
                if self.end_ns is not None and step.stamp_ns < self.end_ns}


class Learner:
    def __init__(self, memory: Memory, settings: LearnerSettings) -> None:
        self.settings = settings
        self.controller = Controller(None, settings.limits, settings.dt,
                                     position_limit=settings.position_limit)
        self.use(memory)
        self._traces: OrderedDict[int, Trace] = OrderedDict()

    def use(self, memory: Memory) -> None:
        """Drive with this memory from now on (the KD-trees are kept when only m changed)."""
        policy = self.controller.policy
        if not len(memory):
            policy = None
        elif isinstance(policy, NearestNeighbourPolicy):
            policy = policy.with_memory(memory)
        else:
            policy = NearestNeighbourPolicy(memory)
        self.memory = memory
        self.controller.policy = policy

    # Executions ---------------------------------------------------------------------------

    def begin_episode(self, episode_id: int) -> None:
        """An episode the learner drives starts: a fresh controller and trace."""
        self.controller.reset()
        self._traces[episode_id] = Trace()
        while len(self._traces) > self.settings.traces_kept:
            self._traces.popitem(last=False)

    def step(self, episode_id: int, inputs: Inputs) -> Step:
        """Drive one step (see Controller.step), kept in the episode's trace."""
        step = self.controller.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y)
        self.record(episode_id, step)
        return step

    def record(self, episode_id: int, step: Step) -> None:
        """Keep a step the controller took in the trace of its episode (if one was begun)."""
        if episode_id in self._traces:
            self._traces[episode_id].steps.append(step)

    def end_episode(self, episode_id: int, end_ns: int) -> None:
        if episode_id in self._traces:
            self._traces[episode_id].end_ns = end_ns

    def add_trace(self, episode_id: int, steps: Sequence[Step], end_ns: int) -> None:
        """The trace of an execution this learner's memory drove elsewhere (e.g. read from a
        bag's decisions), so that its critique can be applied here."""
        self._traces[episode_id] = Trace(list(steps), end_ns)

    # Demonstrations -----------------------------------------------------------------------

    def recorder(self) -> DemonstrationRecorder:
        """A recorder for a demonstration under this learner's limits and control period."""
        settings = self.settings
        return DemonstrationRecorder(settings.limits, settings.dt, settings.from_first_command)

    def with_demonstration(self, episode_id: int, recorder: DemonstrationRecorder,
                           end_ns: int) -> Memory:
        """M with the demonstration of an episode (its steps before end_ns) added."""
        return self.memory.with_demonstration(episode_id, recorder.trajectory(end_ns))

    # Critique -----------------------------------------------------------------------------

    def critique(self, episode_id: int, steps: Sequence[int],
                 labels: Sequence[float]) -> tuple[Memory, list[Change]]:
        """Eq. 3 over per-step labels of an episode this learner drove; the updated memory is
        returned, not used (use() it once it is safely stored).

        Raises:
            CritiqueError: the request cannot be applied; nothing changed.
        """
        trace = self._traces.get(episode_id)
        if trace is None:
            raise CritiqueError(f"episode {episode_id} is not one this learner drove "
                                f"(it keeps the last {self.settings.traces_kept})")
        if trace.end_ns is None:
            raise CritiqueError(f"episode {episode_id} {NOT_ENDED}")
        if len(steps) != len(labels):
            raise CritiqueError(f"{len(steps)} steps but {len(labels)} labels")
        if len(set(steps)) != len(steps):
            raise CritiqueError("a step is labelled more than once")
        by_index = trace.critiquable()
        unknown = [i for i in steps if i not in by_index]
        if unknown:
            raise CritiqueError(f"episode {episode_id} has {len(by_index)} driven steps "
                                f"(numbered from 0); no step {unknown[0]}")
        critiqued = [CritiquedStep(by_index[i].observation, by_index[i].datapoints, float(g))
                     for i, g in sorted(zip(steps, labels, strict=True))]
        return critique_update(self.memory, critiqued, self.settings.kappa, self.settings.cap)
