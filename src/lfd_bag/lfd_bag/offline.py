"""Offline use of recorded bags, with no graph running: a memory built from demonstrations, the
exact rebuild of a learner's memory from its demonstrations and critiques, and the evaluation
of a memory on recorded steps.

Everything runs the code the live learner runs (learner_node.py, controller_node.py): steps from
lfd_learner.inputs.InputSync (bag_contents.py), observations from Controller.observe with the
controller reset at every episode's start, demonstrations from DemonstrationRecorder added with
Learner.with_demonstration, critiques applied with Learner.critique. Settings come from the
learner's section (with `/**`) of a parameter file: control_rate, the Table 1 limits, lookup,
kappa, cap and record_phases.

Segments: what one run of the controller covers.
    episodes  a bag with lfd/episode: each episode that ended, on the steps stamped in
              [start, end]; the last state (stamped end) is observed but not acted on
    marked    a bag with lfd/demonstration: each demonstration a person marked (`teach demo
              start|stop`), on the steps stamped in [start, end), with its trajectory id; an
              episode of a record phase it overlaps is not recorded for its phase, as the
              learner records it only once
    runs      a bag with neither (a teleop recorded with `ros2 bag record` and no marks), split
              with a gap: runs of steps with no more than gap seconds between stamps, each step
              within gap seconds of a command (a person who stops pressing keys ends a run);
              a run ends one control period after its last step, and gets the trajectory id
              after the largest one in the memory so far. Without a gap such a bag has no
              demonstration boundaries and `memory` refuses it (`evaluate` takes it whole)

Demonstrations: the segments in the learner's record_phases (and every marked demonstration and
run), in the order they ended, with trajectory id = episode id (demonstration id); an aborted
episode is not recorded, as in the node. A
segment's commands are those stamped from its start to before its end; each step takes the
last command stamped at or after it and before the next step, and holds the one before if it
has none (demonstration.py).

Rebuild: from the start memory (empty, or the file the learner started from), in the order the
bags recorded them, each demonstration at its episode's END or its STOP mark, each lfd/critique
(with its operators), applied with Learner.critique to the episode's trace rebuilt from its
lfd/decision messages, each lfd/approval, and, after a critique whose operators the learner
executes (operator_update execute), the datapoints they synthesised at the END of the next
episode it drove. Each critique must give the memory revision and the numbers of raised scaling
factors and advised datapoints the learner reported, each approval its datapoints, and the
result the datapoints and revision of the last recorded lfd/memory status; otherwise the
rebuild fails, saying where it parted from the learner.

Evaluation: one step at a time, open loop. At each step the policy pi = NN(o, M) is given the
observation of the recorded inputs and, as its previous command, the command the recorded
driver held at the step before (a stop at a segment's first step), and its command is limited
as Controller.step limits it. On the learner's own episodes, evaluated with the memory it drove
with, this is exactly what the learner chose: the same observations, datapoints, distances and
commands. (The controller's interruptions, by stale inputs or a disable, are not in a bag; in
lockstep on sim time there are none.)
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from lfd_learner.command import STOP, Command, limit_command
from lfd_learner.controller import Controller, InvalidObservation
from lfd_learner.critique_update import CritiqueError
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.inputs import Inputs
from lfd_learner.learner import Learner
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import Memory
from lfd_learner.parameter_file import ParameterFileError, node_parameters
from lfd_learner.policy import NearestNeighbourPolicy

from lfd_bag.bag_contents import (
    OfflineError,
    RecordedApproval,
    RecordedCommand,
    RecordedCritique,
    RecordedDemonstration,
    RecordedEpisode,
    Recording,
    Sync,
    read_recording,
    topic_name,
)

Warn = Callable[[str], None]
INPUTS = ("odom", "ball")
MARKED = "demonstration"  # the phase of a marked demonstration's segment


def read_settings(path: Path, node_name: str = "learner", lookup: str | None = None) -> LearnerSettings:
    """What the node gets from the file (its section over `/**`); lookup overrides.

    Raises:
        OfflineError: the file cannot be read, lacks a parameter or has an invalid one.
    """
    try:
        parameters = node_parameters(path, node_name)
        if lookup:
            parameters["lookup"] = lookup
        return LearnerSettings.from_parameters(parameters)
    except ParameterFileError as error:
        raise OfflineError(str(error)) from None
    except KeyError as error:
        raise OfflineError(f"{path}: {node_name} (its section and /**): {error.args[0]}") from None
    except (TypeError, ValueError) as error:
        raise OfflineError(f"{path}: {error}") from None


def start_learner(settings: LearnerSettings, memory: Memory | None = None) -> Learner:
    """A learner with these settings, from memory (default: empty)."""
    if memory is not None and memory.lookup != settings.lookup:
        raise OfflineError(f"the start memory uses the {memory.lookup!r} lookup, not "
                           f"{settings.lookup!r} (--lookup {memory.lookup} to add to it)")
    return Learner(memory if memory is not None else Memory.empty(settings.lookup), settings)


@dataclass(frozen=True)
class Segment:
    """The steps one run of the controller covers: an episode, or a run of inputs."""

    episode_id: int  # the trajectory id of its demonstration
    phase: str  # "" for a run
    start_ns: int
    end_ns: int  # steps stamped before it are acted on
    steps: Sequence[Inputs]  # in stamp order
    expected_steps: int  # the steps the episode took (the END's count), or the run's
    aborted: bool = False
    marked_over: bool = False  # an episode a marked demonstration overlaps: recorded as that

    def acted(self) -> Sequence[Inputs]:
        return [inputs for inputs in self.steps if inputs.stamp_ns < self.end_ns]

    def commands(self, commands: Sequence[RecordedCommand]) -> list[RecordedCommand]:
        """The commands stamped from the start to before the end, in recorded order."""
        return [c for c in commands if self.start_ns <= c.stamp_ns < self.end_ns]

    @property
    def name(self) -> str:
        if self.phase == MARKED:
            return f"demonstration {self.episode_id}"
        return f"episode {self.episode_id} ({self.phase})" if self.phase else f"run {self.episode_id}"


def _between(steps: Sequence[Inputs], start_ns: int, end_ns: int) -> Sequence[Inputs]:
    """The steps stamped in [start_ns, end_ns]."""
    stamps = [inputs.stamp_ns for inputs in steps]
    return steps[bisect.bisect_left(stamps, start_ns):bisect.bisect_right(stamps, end_ns)]


def episode_segment(episode: RecordedEpisode, steps: Sequence[Inputs],
                    marked: Sequence[RecordedDemonstration] = ()) -> Segment:
    over = any(m.start_ns <= episode.end_ns and episode.start_ns < m.end_ns for m in marked)
    return Segment(episode.episode_id, episode.phase, episode.start_ns, episode.end_ns,
                   _between(steps, episode.start_ns, episode.end_ns), episode.steps,
                   episode.aborted, over)


def marked_segment(demonstration: RecordedDemonstration, steps: Sequence[Inputs]) -> Segment:
    acted = [s for s in _between(steps, demonstration.start_ns, demonstration.end_ns)
             if s.stamp_ns < demonstration.end_ns]
    return Segment(demonstration.demonstration_id, MARKED, demonstration.start_ns,
                   demonstration.end_ns, acted, len(acted))


def run_segments(steps: Sequence[Inputs], commands: Sequence[RecordedCommand], gap: float | None,
                 dt_ns: int, first_id: int) -> list[Segment]:
    """The whole bag as one run; or, with a gap, runs split where stamps are more than gap s
    apart, of the steps within gap s of a command."""
    gap_ns = None if gap is None else round(gap * 1e9)
    command_stamps = sorted(c.stamp_ns for c in commands)

    def active(stamp_ns: int) -> bool:  # a command within gap_ns of it, before or after
        assert gap_ns is not None  # only asked with a gap
        i = bisect.bisect_left(command_stamps, stamp_ns - gap_ns)
        return i < len(command_stamps) and command_stamps[i] <= stamp_ns + gap_ns

    runs: list[list[Inputs]] = []
    for inputs in steps:
        if gap_ns is not None and not active(inputs.stamp_ns):
            runs.append([])  # an idle step ends the run
        elif runs and runs[-1] and (gap_ns is None or inputs.stamp_ns - runs[-1][-1].stamp_ns <= gap_ns):
            runs[-1].append(inputs)
        else:
            runs.append([inputs])
    runs = [run for run in runs if run]
    return [Segment(first_id + i, "", run[0].stamp_ns, run[-1].stamp_ns + dt_ns, run, len(run))
            for i, run in enumerate(runs)]


@dataclass(frozen=True)
class Bag:
    """A bag as read, and its segments (episodes in the order they ended, or runs)."""

    recording: Recording
    segments: list[Segment]

    @classmethod
    def read(cls, path: Path, settings: LearnerSettings, *, remap: dict[str, str] | None, sync: Sync,
             needs: Sequence[str], why: str, warn: Warn, gap: float | None = None,
             first_run_id: int = 1, bounded: bool = False) -> Bag:
        """The bag at path; warns of the steps left out for want of a usable ball frame.

        Raises:
            OfflineError: the bag cannot be read or lacks a topic of needs; or, bounded (the
                segments must be demonstrations), it has no marks, no episodes and no gap.
        """
        remap = remap or {}
        recording = read_recording(path, remap)
        recording.require(needs, remap, why)
        steps = recording.steps(sync, settings.dt)
        if recording.frame_errors:
            warn(f"{recording.path}: {recording.frame_errors} steps without a usable ball frame "
                 "(neither the odometry's nor the robot's) were left out")
        marked = [e for e in recording.events if isinstance(e, RecordedDemonstration)]
        if recording.has("lfd/episode", remap) or marked:
            segments = [marked_segment(e, steps) if isinstance(e, RecordedDemonstration)
                        else episode_segment(e, steps, marked)
                        for e in recording.events if isinstance(e, (RecordedEpisode, RecordedDemonstration))]
            return cls(recording, segments)
        if bounded and gap is None:
            raise OfflineError(
                f"{recording.path} has no demonstration boundaries: no marks on "
                f"{topic_name('lfd/demonstration', remap)} (`teach demo start|stop`), no episodes "
                f"on {topic_name('lfd/episode', remap)}: record one of them (or let `offline "
                "memory` split it into runs with --gap SECONDS, at gaps in the odometry or the "
                "commands)")
        return cls(recording, run_segments(steps, recording.commands, gap, settings.dt_ns,
                                           first_run_id))


def _next_trajectory_id(memory: Memory) -> int:
    return int(memory.trajectory.max()) + 1 if len(memory) else 1


# Demonstrations ---------------------------------------------------------------------------


def records(segment: Segment, settings: LearnerSettings) -> bool:
    """Whether the learner records the segment as a demonstration."""
    if segment.aborted or segment.marked_over:
        return False
    return segment.phase in ("", MARKED) or segment.phase in settings.record_phases


def record_demonstration(learner: Learner, segment: Segment,
                         commands: Sequence[RecordedCommand]) -> DemonstrationRecorder:
    """The segment's demonstration as the learner node records it: the controller reset at the
    start, every step observed, the segment's commands paired with the steps."""
    learner.controller.reset()
    recorder = learner.recorder()
    for inputs in segment.steps:
        try:
            observation = learner.controller.observe(inputs.robot, inputs.ball_x, inputs.ball_y)
        except InvalidObservation:
            continue  # not recorded, as in the node
        recorder.add_observation(inputs.stamp_ns, observation)
    for recorded in segment.commands(commands):
        recorder.add_command(recorded.stamp_ns, recorded.command)  # one not finite is ignored
    return recorder


def add_demonstration(learner: Learner, settings: LearnerSettings, segment: Segment,
                      commands: Sequence[RecordedCommand], warn: Warn) -> tuple[int, int] | None:
    """Add the segment's demonstration to the learner's memory, if the learner records it;
    (trajectory id, datapoints added) if that added any."""
    if not records(segment, settings):
        return None
    recorder = record_demonstration(learner, segment, commands)
    recorded = recorder.steps_before(segment.end_ns)
    if recorded < segment.expected_steps:
        warn(f"{segment.name}: recorded {recorded} of {segment.expected_steps} steps")
    before = len(learner.memory)
    learner.use(learner.with_demonstration(segment.episode_id, recorder, segment.end_ns))
    added = len(learner.memory) - before
    return (segment.episode_id, added) if added else None


@dataclass(frozen=True)
class Built:
    """A memory made offline, and what went into it."""

    memory: Memory
    demonstrations: list[tuple[int, int]]  # (trajectory id, datapoints)
    critiques: int = 0


def build_memory(bags: Sequence[Path], settings: LearnerSettings, *, start: Memory | None = None,
                 remap: dict[str, str] | None = None, sync: Sync = Sync.AUTO,
                 gap: float | None = None, warn: Warn = lambda message: None) -> Built:
    """M = G(TR) from the demonstrations of the bags, in order, added to start.

    Raises:
        OfflineError: a bag cannot be read, lacks odom, ball or cmd_vel, or no bag holds a
            demonstration.
    """
    learner = start_learner(settings, start)
    demonstrations = []
    for path in bags:
        bag = Bag.read(path, settings, remap=remap, sync=sync, needs=(*INPUTS, "cmd_vel"),
                       why="a demonstration", warn=warn, gap=gap,
                       first_run_id=_next_trajectory_id(learner.memory), bounded=True)
        for segment in bag.segments:
            if added := add_demonstration(learner, settings, segment, bag.recording.commands, warn):
                demonstrations.append(added)
    if not demonstrations:
        raise OfflineError(f"no demonstration in {', '.join(map(str, bags))}: no episode of the "
                           f"phases {', '.join(settings.record_phases)}, marked demonstration "
                           "or run with steps")
    return Built(learner.memory, demonstrations)


def rebuild_memory(bags: Sequence[Path], settings: LearnerSettings, *, start: Memory | None = None,
                   remap: dict[str, str] | None = None, sync: Sync = Sync.AUTO,
                   warn: Warn = lambda message: None) -> Built:
    """The learner's memory, exactly: its demonstrations and critiques in the order recorded.

    Raises:
        OfflineError: a bag cannot be read or lacks a topic; a critique cannot be applied (its
            episode did not end or has no decisions in the bag) or does not give what the
            learner reported; the result is not the learner's last recorded memory status.
    """
    learner = start_learner(settings, start)
    demonstrations: list[tuple[int, int]] = []
    critiques = 0
    last_status = None  # (bag, status)
    for path in bags:
        bag = Bag.read(path, settings, remap=remap, sync=sync, needs=(*INPUTS, "cmd_vel"),
                       why="rebuilding the learner's memory", warn=warn, bounded=True)
        segments = iter(bag.segments)  # one per episode and marked demonstration, in order
        ended: dict[int, Segment] = {}
        in_bag = 0
        for event in bag.recording.events:
            if isinstance(event, RecordedCritique):
                in_bag += 1
                _apply_critique(learner, event, in_bag, ended, bag.recording)
            elif isinstance(event, RecordedApproval):
                _apply_approval(learner, event, ended, bag.recording)
            else:
                segment = next(segments)
                if isinstance(event, RecordedEpisode):
                    ended[event.episode_id] = segment
                    if learner.pending and event.phase in settings.drive_phases:
                        _synthesise(learner, event, segment, bag.recording)
                if added := add_demonstration(learner, settings, segment, bag.recording.commands,
                                              warn):
                    demonstrations.append(added)
        critiques += in_bag
        if bag.recording.statuses:
            last_status = (path, bag.recording.statuses[-1])
    memory = learner.memory
    if last_status is not None:
        path, status = last_status
        if (status.datapoints, status.revision) != (len(memory), memory.revision):
            raise OfflineError(
                f"{path}: the learner's last memory status had {status.datapoints} datapoints at "
                f"revision {status.revision}; rebuilt: {len(memory)} at revision {memory.revision} "
                "(did the learner start from a memory file? pass it as --start-from)")
    else:
        warn("no lfd/memory status recorded: the rebuild could not be checked against it")
    return Built(memory, demonstrations, critiques)


def _trace(learner: Learner, episode_id: int, where: str, ended: dict[int, Segment],
           recording: Recording) -> None:
    """Give the learner the trace of an episode it drove, from the bag's decisions."""
    segment = ended.get(episode_id)
    if segment is None:
        raise OfflineError(f"{where}: the episode did not end before it in the bag")
    steps = [step for step in recording.decisions.get(episode_id, [])
             if segment.start_ns <= step.stamp_ns <= segment.end_ns]
    if not steps:
        raise OfflineError(f"{where}: the bag has no lfd/decision of that episode (was "
                           "lfd/decision recorded, and did the learner drive it?)")
    learner.add_trace(episode_id, steps, segment.end_ns)


_START_FROM = "(did the learner start from a memory file? pass it as --start-from)"


def _apply_critique(learner: Learner, critique: RecordedCritique, number: int,
                    ended: dict[int, Segment], recording: Recording) -> None:
    where = f"{recording.path}: critique {number}, of episode {critique.episode_id}"
    _trace(learner, critique.episode_id, where, ended, recording)
    try:
        result = learner.critique(critique.episode_id, critique.steps, critique.g, critique.advice or None)
    except CritiqueError as error:
        raise OfflineError(f"{where}: {error}") from None
    rebuilt = (result.memory.revision, len(result.changes), len(result.advice_changes))
    if rebuilt != (critique.memory_revision, critique.datapoints_updated, critique.datapoints_advised):
        raise OfflineError(
            f"{where}: rebuilt revision {rebuilt[0]} with {rebuilt[1]} scaling factors raised "
            f"and {rebuilt[2]} advised; the learner reported revision {critique.memory_revision} "
            f"with {critique.datapoints_updated} and {critique.datapoints_advised} {_START_FROM}")
    learner.apply(result)


def _apply_approval(learner: Learner, approval: RecordedApproval, ended: dict[int, Segment],
                    recording: Recording) -> None:
    where = f"{recording.path}: approval of episode {approval.episode_id}"
    _trace(learner, approval.episode_id, where, ended, recording)
    try:
        memory = learner.approve(approval.episode_id)
    except CritiqueError as error:
        raise OfflineError(f"{where}: {error}") from None
    added = len(memory) - len(learner.memory)
    if (added, memory.revision) != (approval.datapoints, approval.memory_revision):
        raise OfflineError(f"{where}: rebuilt {added} datapoints at revision {memory.revision}; the "
                           f"learner reported {approval.datapoints} at {approval.memory_revision} "
                           f"{_START_FROM}")
    learner.use(memory)


def _synthesise(learner: Learner, episode: RecordedEpisode, segment: Segment,
                recording: Recording) -> None:
    """The datapoints the operators a critique left pending synthesised in the episode the
    learner drove next (operator_update execute)."""
    learner.begin_episode(episode.episode_id)
    _trace(learner, episode.episode_id, f"{recording.path}: operators executed in episode "
           f"{episode.episode_id}", {episode.episode_id: segment}, recording)
    synthesised = learner.end_episode(episode.episode_id, segment.end_ns)
    if synthesised is not None:
        learner.use(synthesised)


# Evaluation -------------------------------------------------------------------------------


@dataclass(frozen=True)
class EvaluatedStep:
    """One recorded step next to what the policy would have chosen there."""

    bag: Path  # as given to evaluate
    segment: str  # its Segment.name; the same name in two bags is two segments
    episode_id: int
    phase: str
    step: int
    stamp_ns: int
    recorded: Command
    policy: Command
    datapoints: tuple[int, ...]
    distances: tuple[float, ...]


def held_commands(steps: Sequence[Inputs], commands: Sequence[RecordedCommand]) -> list[Command]:
    """The command the driver held at each step, by the rule DemonstrationRecorder pairs them
    with (the last stamped at or after the step and before the next; else the one before; a
    stop before the first), not limited: what was sent."""
    stamps = [inputs.stamp_ns for inputs in steps]
    own: list[Command | None] = [None] * len(stamps)
    for recorded in sorted(commands, key=lambda c: c.stamp_ns):  # stable: then in arrival order
        i = bisect.bisect_right(stamps, recorded.stamp_ns) - 1
        if i >= 0 and recorded.command.is_finite():
            own[i] = recorded.command
    held, result = STOP, []
    for command in own:
        held = command if command is not None else held
        result.append(held)
    return result


def evaluate_segment(policy: NearestNeighbourPolicy, settings: LearnerSettings, bag: Path,
                     segment: Segment, commands: Sequence[RecordedCommand]) -> list[EvaluatedStep]:
    controller = Controller(policy, settings.limits, settings.dt,  # reset, as at a START
                            position_limit=settings.position_limit)
    steps = segment.acted()
    recorded = held_commands(steps, segment.commands(commands))
    evaluated: list[EvaluatedStep] = []
    previous = STOP
    for inputs, command in zip(steps, recorded, strict=True):
        try:
            observation = controller.observe(inputs.robot, inputs.ball_x, inputs.ball_y)
        except InvalidObservation:
            previous = command  # no step: the node stopped (and took no decision)
            continue
        action = policy.act(observation, previous)
        chosen = limit_command(action.command, previous, settings.limits, settings.dt)
        evaluated.append(EvaluatedStep(bag, segment.name, segment.episode_id, segment.phase,
                                       len(evaluated), inputs.stamp_ns, command, chosen,
                                       action.datapoints, action.distances))
        previous = command
    return evaluated


def evaluate(bags: Sequence[Path], memory: Memory, settings: LearnerSettings, *,
             phases: Sequence[str] = (), remap: dict[str, str] | None = None,
             sync: Sync = Sync.AUTO, gap: float | None = None,
             warn: Warn = lambda message: None) -> list[EvaluatedStep]:
    """The policy of memory on every acted step of the bags' segments (of phases, if given).

    Raises:
        OfflineError: the memory is empty, a bag cannot be read or lacks a topic, or no segment
            has a step.
    """
    if not len(memory):
        raise OfflineError("the memory is empty: there is no policy to evaluate")
    policy = NearestNeighbourPolicy(memory)
    evaluated: list[EvaluatedStep] = []
    for path in bags:
        bag = Bag.read(path, settings, remap=remap, sync=sync, needs=(*INPUTS, "cmd_vel"),
                       why="an evaluation", warn=warn, gap=gap)
        for segment in bag.segments:
            if not (phases and segment.phase) or segment.phase in phases:  # every run
                evaluated += evaluate_segment(policy, settings, path, segment,
                                              bag.recording.commands)
    if not evaluated:
        which = f" of the phases {', '.join(phases)}" if phases else ""
        raise OfflineError(f"no step to evaluate in {', '.join(map(str, bags))}: no episode{which} "
                           "(or run) with steps")
    return evaluated
