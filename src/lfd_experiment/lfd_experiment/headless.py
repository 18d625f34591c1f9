"""The graph's modules run without ROS: the simulator's world, the teacher's and the learner's
controllers and the critic's range mapping, called in the order the lockstep graph calls them,
minus the messages between them. For the same parameters, conditions and seed it gives the same
memory and the same outcomes as the ROS graph (test/test_experiment*.py checks it).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange, critiqued_steps
from lfd_learner.command import STOP
from lfd_learner.controller import Controller, Step
from lfd_learner.learner import Learner
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import Memory
from lfd_learner.parameter_file import node_parameters
from lfd_sim.teacher import TeacherPolicy, TeacherRules
from lfd_sim.world import EpisodeInfo, InitialCondition, Outcome, World, WorldConfig, measured_inputs


class HeadlessGraph:
    """Simulator, teacher and learner as plain objects, with the simulator's clock."""

    def __init__(self, parameters: Path, memory: Memory | None = None) -> None:
        simulator = node_parameters(parameters, "simulator")
        teacher = node_parameters(parameters, "teacher")
        self.config = WorldConfig.from_parameters(simulator)
        self.world = World(self.config)
        limits, dt = self.config.limits, self.config.dt
        self.dt_ns = round(dt * 1e9)
        self.reset_gap_ns = round(simulator["reset_gap"] * 1e9)
        rules = TeacherRules.from_parameters(teacher)
        self.teacher = Controller(TeacherPolicy(rules, limits, dt), limits, dt)
        self.teacher_phases = list(teacher["drive_phases"])
        self.teacher_limits = bool(teacher["limit_commands"])  # else it sends what it wants
        settings = LearnerSettings.from_parameters(node_parameters(parameters, "learner"))
        self.learner = Learner(Memory.empty(settings.lookup) if memory is None else memory, settings)
        self.learner_phases = settings.drive_phases
        self.record_phases = settings.record_phases
        self._time_ns = self.reset_gap_ns  # as the simulator's lockstep clock
        self._next_episode_id = 1
        self._last: EpisodeRecord | None = None

    def run_episode(self, phase: str, initial: InitialCondition) -> EpisodeInfo:
        episode_id = self._next_episode_id
        self._next_episode_id += 1
        self._time_ns += self.reset_gap_ns
        start_ns = self._time_ns
        state = self.world.reset(initial)
        teacher_drives = phase in self.teacher_phases
        learner_drives = not teacher_drives and phase in self.learner_phases
        recorder = self.learner.recorder() if phase in self.record_phases else None
        self.teacher.reset()
        if learner_drives:
            self.learner.begin_episode(episode_id)
        else:
            self.learner.controller.reset()
        stamps, robot, ball, decisions = [], [], [], []
        outcome = Outcome.NONE
        while True:
            inputs = measured_inputs(state, self._time_ns)
            stamps.append(self._time_ns)
            robot.append((inputs.robot.x, inputs.robot.y, inputs.robot.theta))
            ball.append((inputs.ball_x, inputs.ball_y))
            if outcome is not Outcome.NONE:
                break
            command = sent = STOP
            if teacher_drives:
                taken = self.teacher.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y)
                command, sent = taken.command, taken.command if self.teacher_limits else taken.wanted
            elif learner_drives and self.learner.controller.policy is not None:
                step: Step = self.learner.step(episode_id, inputs)
                decisions.append(step)
                command = sent = step.command
            if recorder is not None:
                observation = self.learner.controller.observe(inputs.robot, inputs.ball_x, inputs.ball_y)
                recorder.add_observation(inputs.stamp_ns, observation)
                recorder.add_command(inputs.stamp_ns, sent)
            state, outcome = self.world.step(command)
            self._time_ns += self.dt_ns
        end_ns = self._time_ns
        if learner_drives:
            synthesised = self.learner.end_episode(episode_id, end_ns)
            if synthesised is not None:
                self.learner.use(synthesised)
        if recorder is not None:
            self.learner.use(self.learner.with_demonstration(episode_id, recorder, end_ns))
        self._last = EpisodeRecord(
            episode_id=episode_id, phase=phase, initial=initial, outcome=outcome,
            start_ns=start_ns, end_ns=end_ns, steps=state.step,
            stamps_ns=np.array(stamps, dtype=np.int64), robot=np.array(robot), ball=np.array(ball),
            decisions=tuple(decisions))
        return EpisodeInfo(episode_id, phase, initial, start_ns, end_ns, outcome, state.step)

    def record(self, info: EpisodeInfo) -> EpisodeRecord:
        if self._last is None or self._last.episode_id != info.episode_id:
            raise ValueError(f"episode {info.episode_id} is not the one that ran last")
        return self._last

    def critique(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> int:
        steps, labels, advice = critiqued_steps(record, ranges)
        result = self.learner.critique(record.episode_id, steps, labels, advice)
        self.learner.apply(result)
        return len(result.changes) + len(result.advice_changes)

    def approve(self, record: EpisodeRecord) -> int:
        memory = self.learner.approve(record.episode_id)
        added = len(memory) - len(self.learner.memory)
        self.learner.use(memory)
        return added

    @property
    def memory(self) -> Memory:
        return self.learner.memory


def demonstrated_memory(parameters: Path, conditions: Sequence[InitialCondition]) -> Memory:
    """The learner's memory after the teacher demonstrated from each of the initial conditions,
    as the graph would build it (in a fraction of a second instead of their real time)."""
    graph = HeadlessGraph(parameters)
    for initial in conditions:
        graph.run_episode("train", initial)
    return graph.memory
