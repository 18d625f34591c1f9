"""The learner of the paper with no transport: its memory M, the policy pi = NN(o, M) it drives
with, the traces of the episodes it drove, and the update M' = U(M, g) of a critique; beyond
the paper, advice operators in a critique and executions the teacher approves.

Operators (settings.operator_update):
    credit   credited to the datapoints whose actions were executed at the operator's steps
             (critique_update.py); the next execution drives with the corrected memory
    execute  as A-OPI does: the learner executes the operator on its next driven episode (the
             repeat) at the same steps, and the steps it executed so become datapoints of their
             own (origin operator); the critique's labels update M by Eq. 3 as usual
An approved execution enters M as a trajectory of its own (origin approved).

The learner node (learner_node.py) and the headless experiment both run this class, so that the
same episodes and critiques give the same memory whichever runs it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lfd_learner.command import STOP, Command
from lfd_learner.controller import Controller, Policy, Step
from lfd_learner.critique_update import AdviceChange, Change, CritiquedStep, CritiqueError, critique_update
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.inputs import Inputs
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import APPROVED, OMEGA, OPERATOR, Memory, Trajectory, V
from lfd_learner.operators import ACTION_OF_KIND, Advice, offset
from lfd_learner.policy import Action, NearestNeighbourPolicy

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


@dataclass(frozen=True)
class CritiqueResult:
    """A critique as the learner would apply it: the memory after it, what changed, and (update
    execute) the operators its next driven episode will execute, by step index."""

    memory: Memory
    changes: list[Change]
    advice_changes: list[AdviceChange]
    pending: dict[int, Advice]


class AdvisedPolicy:
    """A policy with operators executed at given step indices of the controller that steps with
    it (update execute): the offset u of the operator is added to the command, or u_t - u_(t-1)
    to a delta policy's (operators.py)."""

    def __init__(self, policy: Policy, advice: dict[int, Advice], delta: bool, dt: float,
                 controller: Controller) -> None:
        self.policy, self.advice, self.delta, self.dt = policy, advice, delta, dt
        self.controller = controller  # whose index is the step being taken
        self._previous_offset = [0.0, 0.0]

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        action = self.policy.act(observation, previous)
        u = [0.0, 0.0]
        advice = self.advice.get(self.controller.index)
        if advice is not None:
            kind = advice.operator.kind
            u[ACTION_OF_KIND[kind]] = offset(kind, advice.signed, observation, action.command.omega, self.dt)
        du = [a - b for a, b in zip(u, self._previous_offset, strict=True)] if self.delta else u
        self._previous_offset = u
        command = Command(action.command.v + du[V], action.command.omega + du[OMEGA])
        return replace(action, command=command)


def trajectory_of(steps: Sequence[Step], before: Command = STOP) -> Trajectory:
    """Executed steps as a trajectory: their observations, the deltas of the commands sent (from
    before, the command sent before the first), and the commands the policy gave."""
    sent = [before, *(step.command for step in steps)]
    actions = [(b.omega - a.omega, b.v - a.v) for a, b in zip(sent[:-1], sent[1:], strict=True)]
    return Trajectory(np.array([step.observation for step in steps]).reshape(-1, 6),
                      np.array(actions).reshape(-1, 2),
                      np.array([(step.wanted.omega, step.wanted.v) for step in steps]).reshape(-1, 2))


class Learner:
    def __init__(self, memory: Memory, settings: LearnerSettings) -> None:
        self.settings = settings
        self.options = settings.policy_options()
        self.controller = Controller(None, settings.limits, settings.dt,
                                     position_limit=settings.position_limit)
        self.policy: NearestNeighbourPolicy | None = None
        self._pending: dict[int, Advice] = {}  # update execute: for the next driven episode
        self._advised: tuple[int, AdvisedPolicy] | None = None  # the episode executing them
        self.use(memory)
        self._traces: OrderedDict[int, Trace] = OrderedDict()

    def use(self, memory: Memory) -> None:
        """Drive with this memory from now on (the KD-trees are kept when only m or advice
        changed)."""
        if not len(memory):
            self.policy = None
        elif self.policy is not None:
            self.policy = self.policy.with_memory(memory)
        else:
            self.policy = NearestNeighbourPolicy(memory, self.options)
        self.memory = memory
        if self._advised is not None and self.policy is not None:
            self._advised[1].policy = self.policy
        else:
            self.controller.policy = self.policy

    @property
    def pending(self) -> bool:
        """Operators of a critique wait to be executed in the next driven episode."""
        return bool(self._pending)

    # Executions ---------------------------------------------------------------------------

    def begin_episode(self, episode_id: int) -> None:
        """An episode the learner drives starts: a fresh controller and trace; operators a
        critique left pending (update execute) are executed in it."""
        self.controller.reset()
        self.controller.policy = self.policy
        self._advised = None
        if self._pending and self.policy is not None:
            advised = AdvisedPolicy(self.policy, self._pending, self.options.actions == "delta",
                                    self.settings.dt, self.controller)
            self._advised = (episode_id, advised)
            self.controller.policy = advised
            self._pending = {}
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

    def end_episode(self, episode_id: int, end_ns: int) -> Memory | None:
        """The episode ended; the memory with the datapoints its operators synthesised (update
        execute), to be stored and used, or None when there are none."""
        if episode_id in self._traces:
            self._traces[episode_id].end_ns = end_ns
        if self._advised is None or self._advised[0] != episode_id:
            return None
        advice = self._advised[1].advice
        self._advised = None
        self.controller.policy = self.policy
        steps = self._traces[episode_id].critiquable() if episode_id in self._traces else {}
        advised = [i for i in sorted(steps) if i in advice]
        memory = self.memory
        for run in np.split(np.array(advised, dtype=int), np.flatnonzero(np.diff(advised) != 1) + 1):
            if len(run):
                before = steps[run[0] - 1].command if run[0] - 1 in steps else STOP
                memory = memory.with_demonstration(
                    episode_id, trajectory_of([steps[i] for i in run], before), OPERATOR)
        return None if memory is self.memory else memory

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

    def _ended_trace(self, episode_id: int) -> Trace:
        trace = self._traces.get(episode_id)
        if trace is None:
            raise CritiqueError(f"episode {episode_id} is not one this learner drove "
                                f"(it keeps the last {self.settings.traces_kept})")
        if trace.end_ns is None:
            raise CritiqueError(f"episode {episode_id} {NOT_ENDED}")
        return trace

    def critique(self, episode_id: int, steps: Sequence[int], labels: Sequence[float],
                 advice: Sequence[Advice | None] | None = None) -> CritiqueResult:
        """Eq. 3 over per-step labels of an episode this learner drove, with an operator at some
        steps; the result is returned, not applied (apply() it once its memory is stored).

        Raises:
            CritiqueError: the request cannot be applied; nothing changed.
        """
        trace = self._ended_trace(episode_id)
        if len(steps) != len(labels):
            raise CritiqueError(f"{len(steps)} steps but {len(labels)} labels")
        advice = list(advice) if advice is not None else [None] * len(steps)
        if len(advice) != len(steps):
            raise CritiqueError(f"{len(steps)} steps but {len(advice)} operators")
        if len(set(steps)) != len(steps):
            raise CritiqueError("a step is labelled more than once")
        by_index = trace.critiquable()
        unknown = [i for i in steps if i not in by_index]
        if unknown:
            raise CritiqueError(f"episode {episode_id} has {len(by_index)} driven steps "
                                f"(numbered from 0); no step {unknown[0]}")
        execute = self.settings.operator_update == "execute"
        critiqued = [CritiquedStep(by_index[i].observation, by_index[i].datapoints, float(g),
                                   by_index[i].neighbours, None if execute else a)
                     for i, g, a in sorted(zip(steps, labels, advice, strict=True), key=lambda t: t[0])]
        if execute:
            for step, a in zip(critiqued, advice, strict=True):
                if a is not None and step.g == 1.0:
                    raise CritiqueError(f"operator {a} on a step labelled good")
        memory, changes, advice_changes = critique_update(
            self.memory, critiqued, self.settings.kappa, self.settings.cap, self.settings.groups)
        pending = {i: a for i, a in zip(steps, advice, strict=True) if execute and a is not None}
        return CritiqueResult(memory, changes, advice_changes, pending)

    def apply(self, result: CritiqueResult) -> None:
        """Use a critique's memory (once stored) and arm its operators for the next execution."""
        self.use(result.memory)
        if result.pending:
            self._pending = dict(result.pending)

    # Approval -----------------------------------------------------------------------------

    def approve(self, episode_id: int) -> Memory:
        """M with an execution the teacher approved as a trajectory of its own (origin
        approved); returned, not used.

        Raises:
            CritiqueError: not an episode this learner drove and kept, not ended, or approved
                already.
        """
        trace = self._ended_trace(episode_id)
        if ((self.memory.trajectory == episode_id) & (self.memory.origin == APPROVED)).any():
            raise CritiqueError(f"episode {episode_id} is approved already")
        steps = [trace.critiquable()[i] for i in sorted(trace.critiquable())]
        if not steps:
            raise CritiqueError(f"episode {episode_id} has no driven steps to approve")
        return self.memory.with_demonstration(episode_id, trajectory_of(steps), APPROVED)
