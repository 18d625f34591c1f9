"""The offline tools (lfd_bag offline) on bags written message by message: what each makes of
a known session is compared with the same thing built by hand from the learner's own parts
(inputs.pair, ObservationTracker, DemonstrationRecorder, Memory, Controller, Learner), exactly:
memory files byte for byte, evaluated commands as floats.

No ROS graph runs here; the tools are called as `ros2 run lfd_bag offline` calls them (main).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from lfd_bag.offline_cli import main
from lfd_learner.command import Command, Limits
from lfd_learner.controller import Controller, Step
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.inputs import Inputs
from lfd_learner.learner import Learner
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.memory_file import load_memory, memory_bytes, save_memory
from lfd_learner.observations import ObservationTracker
from lfd_learner.policy import NearestNeighbourPolicy
from offline_bags import DT_NS, State, TestBag, commands, inputs_of, states

from lfd_msgs.msg import DemonstrationEvent, EpisodeEvent

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
LIMITS = Limits()  # config/lfd.yaml: Table 1
DT = 0.04
START, END = EpisodeEvent.START, EpisodeEvent.END


def offline(*args: object) -> int:
    return main([*map(str, args), "--params", str(PARAMETERS)])


@dataclass
class Episode:
    """What the by-hand build needs of an episode, and what it holds."""

    episode_id: int
    start_ns: int
    end_ns: int
    inputs: list[Inputs]
    commands: list[tuple[int, Command]] = field(default_factory=list)  # the teacher's, on its steps

    def demonstration(self) -> DemonstrationRecorder:
        """By hand: the learner's observations of every state, the teacher's commands."""
        tracker = ObservationTracker()
        recorder = DemonstrationRecorder(LIMITS, DT)
        for inputs in self.inputs:
            recorder.add_observation(inputs.stamp_ns, tracker.observe(inputs.robot, inputs.ball_x,
                                                                      inputs.ball_y))
        for stamp, command in self.commands:
            recorder.add_command(stamp, command)
        return recorder


def by_hand(episodes: list[Episode], lookup: str = "grouped") -> Memory:
    return Memory.from_demonstrations(
        [(e.episode_id, e.demonstration().trajectory(e.end_ns)) for e in episodes], lookup)


def write_episode(bag: TestBag, episode_id: int, phase: str, start_ns: int, run: list[State],
                  sent: list[Command | None], outcome: int = EpisodeEvent.OUTCOME_SUCCESS,
                  robot_frame_steps: range = range(0)) -> Episode:
    """An episode as the simulator and a teacher publish it: START (logged after the first
    inputs), each state's odometry and ball pose (the ball logged first at odd steps, in the
    robot's frame at robot_frame_steps), the teacher's command for each state (none where sent
    is None), the last state's too, though the episode ended on it; END."""
    steps = len(run) - 1
    episode = Episode(episode_id, start_ns, start_ns + steps * DT_NS, [])
    for i, (state, command) in enumerate(zip(run, sent, strict=True)):
        stamp = start_ns + i * DT_NS
        frame = "base_link" if i in robot_frame_steps else "odom"
        episode.inputs.append(bag.inputs(stamp, state, frame, ball_first=i % 2 == 1))
        if i == 0:
            bag.episode(START, episode_id, phase, start_ns, log_ns=start_ns + 1_500_000)
        if command is not None:
            bag.command(stamp, command)
            if i < steps:
                episode.commands.append((stamp, command))
    bag.episode(END, episode_id, phase, start_ns, episode.end_ns, steps, outcome)
    return episode


def write_demonstrations(path: Path) -> list[Episode]:
    """A session: train episodes 2 and 5 among episodes the learner does not record (the
    teacher's own, a critique episode, an aborted train episode) and inputs between episodes.
    Episode 2 has a step with two commands (the later counts), one with none (it holds the one
    before) and a command that is not finite (ignored); episode 5 gives the ball in the robot's
    frame for ten steps."""
    recorded = []
    with TestBag(path) as bag:
        write_episode(bag, 1, "teacher", 1_000_000_000, states(11, 1), commands(11, 1))
        start = 2_000_000_000
        sent: list[Command | None] = list(commands(26, 2))
        sent[7] = None
        episode = write_episode(bag, 2, "train", start, states(26, 2), sent)
        for i, command in ((5, Command(0.3, -0.4)), (9, Command(math.nan, 0.0))):  # arriving late
            stamp = start + i * DT_NS
            bag.command(stamp, command, log_ns=episode.end_ns + 5_000_000)
            episode.commands.append((stamp, command))
        recorded.append(episode)
        for i, state in enumerate(states(3, 9)):  # between episodes: nobody's inputs
            bag.inputs(episode.end_ns + (i + 5) * DT_NS, state)
        write_episode(bag, 3, "critique", 4_000_000_000, states(11, 3), commands(11, 3))
        write_episode(bag, 4, "train", 5_000_000_000, states(7, 4), commands(7, 4),
                      outcome=EpisodeEvent.OUTCOME_ABORTED)
        recorded.append(write_episode(bag, 5, "train", 6_000_000_000, states(31, 5), commands(31, 5),
                                      robot_frame_steps=range(10, 20)))
    return recorded


@pytest.fixture(scope="module")
def demonstrations(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Episode]]:
    bag = tmp_path_factory.mktemp("demonstrations") / "bag"
    return bag, write_demonstrations(bag)


@pytest.mark.parametrize("lookup", ["grouped", "joint"])
def test_the_train_episodes_give_the_memory_the_learner_records(
        demonstrations: tuple[Path, list[Episode]], tmp_path: Path, lookup: str) -> None:
    bag, episodes = demonstrations
    assert offline("memory", bag, "-o", tmp_path / "memory.npz", "--lookup", lookup) == 0
    assert (tmp_path / "memory.npz").read_bytes() == memory_bytes(by_hand(episodes, lookup))
    memory = load_memory(tmp_path / "memory.npz")
    assert sorted(set(memory.trajectory.tolist())) == [2, 5]
    assert len(memory) == 25 + 30


def test_bags_are_read_in_order_and_start_from_adds_to_a_memory(tmp_path: Path) -> None:
    with TestBag(tmp_path / "first") as bag:
        first = write_episode(bag, 7, "train", 1_000_000_000, states(21, 7), commands(21, 7))
    with TestBag(tmp_path / "second") as bag:
        second = write_episode(bag, 3, "train", 1_000_000_000, states(16, 8), commands(16, 8))
    expected = memory_bytes(by_hand([first, second]))
    assert offline("memory", tmp_path / "first", tmp_path / "second", "-o", tmp_path / "both.npz") == 0
    assert (tmp_path / "both.npz").read_bytes() == expected
    assert offline("memory", tmp_path / "first", "-o", tmp_path / "first.npz") == 0
    assert offline("memory", tmp_path / "second", "--start-from", tmp_path / "first.npz",
                   "-o", tmp_path / "added.npz") == 0
    assert (tmp_path / "added.npz").read_bytes() == expected


def write_teleop(path: Path, runs: list[range]) -> list[list[tuple[Inputs, int, Command]]]:
    """A person's teleop recorded with `ros2 bag record`: odometry at 25 Hz, a ball tracker of
    its own clock (stamps 10 ms after the odometry's), plain Twist commands between them, no
    episodes; odometry and ball poses logged 2 ms after their stamps, a Twist at its receive
    time. Per run, each odometry's step as `latest` pairs it: its inputs with the newest ball
    pose, and the command received (logged) in its control period."""
    start = 1_000_000_000
    run_states = {i: state for run in runs for i, state in zip(run, states(len(run), run[0]), strict=True)}
    sent = {i: command for run in runs for i, command in zip(run, commands(len(run), run[0]), strict=True)}
    expected = []
    with TestBag(path, stamped=False) as bag:
        for run in runs:
            # Ticks are every 40 ms from the first input's log time (odometry 0's), so each
            # odometry is logged at a tick. The tracker resumes a step before the odometry.
            balls = {}
            for i in (run if run[0] == 0 else [run[0] - 1, *run]):
                stamp = start + i * DT_NS
                ball = run_states.get(i, run_states[run[0]])
                balls[i] = bag.ball(stamp + 10_000_000, ball.ball_x, ball.ball_y, log_ns=stamp + 12_000_000)
                if i in run:
                    odometry = bag.odometry(stamp, run_states[i].robot, log_ns=stamp + 2_000_000)
                    bag.command(stamp + 20_000_000, sent[i])  # a Twist: logged then
                    # At the tick of odometry i the newest ball pose is the one of the step before.
                    if i - 1 in balls:
                        expected.append((inputs_of(odometry, balls[i - 1]), stamp + 20_000_000, sent[i]))
    return expected


def teleop_demonstration(steps: list[tuple[Inputs, int, Command]]) -> DemonstrationRecorder:
    tracker = ObservationTracker()
    recorder = DemonstrationRecorder(LIMITS, DT)
    for inputs, command_ns, command in steps:
        recorder.add_observation(inputs.stamp_ns, tracker.observe(inputs.robot, inputs.ball_x,
                                                                  inputs.ball_y))
        recorder.add_command(command_ns, command)
    return recorder


def test_a_teleop_without_boundaries_is_refused_or_split_by_gap(tmp_path: Path) -> None:
    runs = [range(0, 30), range(80, 100)]  # 2 s without odometry between them
    steps = write_teleop(tmp_path / "teleop", runs)
    assert len(steps) == 29 + 20  # the first tick has no ball pose yet

    # --gap: a demonstration per run, each ending one control period after its last step.
    assert offline("memory", tmp_path / "teleop", "--gap", "0.5", "-o", tmp_path / "runs.npz") == 0
    per_run = [(trajectory_id, teleop_demonstration(run).trajectory(run[-1][0].stamp_ns + DT_NS))
               for trajectory_id, run in ((1, steps[:29]), (2, steps[29:]))]
    assert (tmp_path / "runs.npz").read_bytes() == memory_bytes(Memory.from_demonstrations(per_run))

    # Without: no boundaries, no memory (one long demonstration would span the idle time).
    assert offline("memory", tmp_path / "teleop", "-o", tmp_path / "whole.npz") == 1
    assert not (tmp_path / "whole.npz").exists()

    # Pairing by equal stamps finds no step: odometry and ball poses never share a stamp.
    assert offline("memory", tmp_path / "teleop", "--input-sync", "exact", "--gap", "0.5",
                   "-o", tmp_path / "no.npz") == 1
    assert not (tmp_path / "no.npz").exists()


def test_gap_splits_where_the_commands_pause(tmp_path: Path) -> None:
    """Odometry never stops; the person stops pressing keys for 1.2 s: two runs, of the steps
    within the gap of a command."""
    run = states(60, 3)
    sent = commands(60, 3)
    with TestBag(tmp_path / "teleop") as bag:
        steps = []
        for i, state in enumerate(run):
            steps.append(bag.inputs(i * DT_NS + DT_NS, state))
            if not 20 <= i < 50:
                bag.command(i * DT_NS + DT_NS, sent[i])
    assert offline("memory", tmp_path / "teleop", "--gap", "0.5", "-o", tmp_path / "runs.npz") == 0
    memory = load_memory(tmp_path / "runs.npz")
    # Run 1: steps 0-19, and 20-31 within 0.5 s of command 19; run 2: steps 50-59 and the 12
    # before them within 0.5 s of command 50, left out as at rest before the first command.
    assert [int((memory.trajectory == t).sum()) for t in (1, 2)] == [32, 10]

    def recorded(indices: range, end_ns: int) -> Trajectory:
        tracker, recorder = ObservationTracker(), DemonstrationRecorder(LIMITS, DT)
        for i in indices:
            inputs = steps[i]
            recorder.add_observation(inputs.stamp_ns, tracker.observe(inputs.robot, inputs.ball_x,
                                                                      inputs.ball_y))
            if not 20 <= i < 50:
                recorder.add_command(inputs.stamp_ns, sent[i])
        return recorder.trajectory(end_ns)

    expected = Memory.from_demonstrations([(1, recorded(range(0, 32), steps[31].stamp_ns + DT_NS)),
                                           (2, recorded(range(38, 60), steps[59].stamp_ns + DT_NS))])
    assert (tmp_path / "runs.npz").read_bytes() == memory_bytes(expected)


def test_marked_demonstrations_segment_the_bag(tmp_path: Path) -> None:
    """A person's demonstrations marked start/stop (lfd/demonstration) next to a base that never
    stops publishing: each is the steps in [start, end), from the first non-zero command; one
    over a train episode takes its place; a STOP-less START adds nothing."""
    run = states(100, 4)
    sent = [Command(0.0, 0.0)] * 5 + commands(95, 4)  # the person reacts after 5 steps
    marks = [(3, 10, 40), (4, 60, 90)]  # (id, first step, end step)
    with TestBag(tmp_path / "bag") as bag:
        inputs = []
        for i, state in enumerate(run):
            stamp = i * DT_NS + DT_NS
            inputs.append(bag.inputs(stamp, state))
            if i == 62:
                bag.episode(START, 9, "train", stamp)
            bag.command(stamp, sent[i - 10] if 10 <= i < 40 else sent[i - 60] if 60 <= i < 90
                        else Command(0.0, 0.0))
        bag.episode(END, 9, "train", 62 * DT_NS + DT_NS, 70 * DT_NS + DT_NS, 8)
        for demonstration_id, first, end in marks:
            bag.mark(DemonstrationEvent.START, demonstration_id, inputs[first].stamp_ns)
            bag.mark(DemonstrationEvent.STOP, demonstration_id, inputs[first].stamp_ns,
                     inputs[end].stamp_ns, end - first - 5)
        bag.mark(DemonstrationEvent.START, 5, inputs[95].stamp_ns)
    assert offline("memory", tmp_path / "bag", "-o", tmp_path / "memory.npz") == 0

    def by_hand(first: int, end: int) -> Trajectory:
        tracker, recorder = ObservationTracker(), DemonstrationRecorder(LIMITS, DT)
        for i in range(first, end):
            recorder.add_observation(inputs[i].stamp_ns, tracker.observe(
                inputs[i].robot, inputs[i].ball_x, inputs[i].ball_y))
            recorder.add_command(inputs[i].stamp_ns, sent[i - first])
        return recorder.trajectory(inputs[end].stamp_ns)

    expected = Memory.from_demonstrations([(d, by_hand(first, end)) for d, first, end in marks])
    assert len(expected) == 25 + 25
    assert (tmp_path / "memory.npz").read_bytes() == memory_bytes(expected)
    # The learner's memory, rebuilt: the same (the bag has no status to check it against).
    assert offline("rebuild", tmp_path / "bag", "-o", tmp_path / "rebuilt.npz") == 0
    assert (tmp_path / "rebuilt.npz").read_bytes() == memory_bytes(expected)


# Critiques and decisions --------------------------------------------------------------------


def drive(memory: Memory, start_ns: int, run: list[State], bag: TestBag, episode_id: int,
          revision: int) -> list[Step]:
    """An episode the learner drives with memory, as its node publishes it: the inputs, and per
    step its command and decision (on the last state too, as the node acts on it)."""
    controller = Controller(NearestNeighbourPolicy(memory), LIMITS, DT)
    steps = []
    for i, state in enumerate(run):
        stamp = start_ns + i * DT_NS
        inputs = bag.inputs(stamp, state)
        if i == 0:
            bag.episode(START, episode_id, "critique", start_ns)
        step = controller.step(stamp, inputs.robot, inputs.ball_x, inputs.ball_y)
        bag.command(stamp, step.command)
        bag.decision(step, episode_id, revision)
        steps.append(step)
    end_ns = start_ns + (len(run) - 1) * DT_NS
    bag.episode(END, episode_id, "critique", start_ns, end_ns, len(run) - 1,
                EpisodeEvent.OUTCOME_TIMEOUT)
    return steps


@dataclass
class CritiqueSession:
    bag: Path
    memories: list[Memory]  # by revision
    driven: dict[int, tuple[int, list[Step]]]  # episode id -> (revision driven with, steps)


@pytest.fixture(scope="module")
def critique_session(tmp_path_factory: pytest.TempPathFactory) -> CritiqueSession:
    """Two demonstrations, then two critique episodes each critiqued after it ended (the second
    driven with the memory the first critique left), as the learner would apply them. The
    first critique is logged before the END of its episode, as a recorder that fell behind
    logs them, but published after it."""
    path = tmp_path_factory.mktemp("critique") / "bag"
    with TestBag(path) as bag:
        demonstrations = [write_episode(bag, 1, "train", 1_000_000_000, states(41, 11), commands(41, 11)),
                          write_episode(bag, 2, "train", 3_000_000_000, states(36, 12), commands(36, 12))]
        learner = Learner(by_hand(demonstrations), LearnerSettings(LIMITS, DT))
        memories, driven = [learner.memory], {}
        for episode_id, start_ns, seed in ((3, 5_000_000_000, 13), (4, 7_000_000_000, 14)):
            steps = drive(learner.memory, start_ns, states(31, seed), bag, episode_id,
                          learner.memory.revision)
            driven[episode_id] = (learner.memory.revision, steps)
            end_ns = steps[-1].stamp_ns
            learner.add_trace(episode_id, steps, end_ns)
            labels = [0.0 if i < 12 else 1.0 for i in range(30)]
            result = learner.critique(episode_id, list(range(30)), labels)
            memory, changes = result.memory, result.changes
            learner.apply(result)
            memories.append(memory)
            log_ns = end_ns + (-1_000_000 if episode_id == 3 else 50_000_000)
            bag.critique(episode_id, list(range(30)), labels, memory.revision, len(changes),
                         log_ns=log_ns, publish_ns=end_ns + 50_000_000)
            bag.status(len(memory), memory.revision, end_ns + 60_000_000)
    return CritiqueSession(path, memories, driven)


def test_the_rebuild_applies_each_critique_to_its_episodes_decisions(
        critique_session: CritiqueSession, tmp_path: Path) -> None:
    assert offline("rebuild", critique_session.bag, "-o", tmp_path / "rebuilt.npz") == 0
    assert (tmp_path / "rebuilt.npz").read_bytes() == memory_bytes(critique_session.memories[-1])
    assert critique_session.memories[-1].revision == 2
    # Built from the demonstrations alone: the memory before the critiques.
    assert offline("memory", critique_session.bag, "-o", tmp_path / "m0.npz") == 0
    assert (tmp_path / "m0.npz").read_bytes() == memory_bytes(critique_session.memories[0])


def test_the_policy_evaluated_on_the_episodes_it_drove_chose_what_it_sent(
        critique_session: CritiqueSession, tmp_path: Path) -> None:
    """One step at a time from the recorded previous command: the learner's own decisions."""
    for revision, memory in enumerate(critique_session.memories[:2]):
        save_memory(memory, tmp_path / f"m{revision}.npz")
        output = tmp_path / f"evaluation_{revision}.csv"
        assert offline("evaluate", critique_session.bag, "--memory", tmp_path / f"m{revision}.npz",
                       "-o", output, "--phases", "critique") == 0
        with output.open() as file:
            rows = list(csv.DictReader(file))
        assert [int(r["episode"]) for r in rows] == [3] * 30 + [4] * 30  # the last states: not acted on
        for episode_id, (driven_with, steps) in critique_session.driven.items():
            of_episode = [r for r in rows if int(r["episode"]) == episode_id]
            for row, step in zip(of_episode, steps[:-1], strict=True):
                assert (int(row["step"]), int(row["stamp_ns"])) == (step.index, step.stamp_ns)
                assert Command(float(row["recorded_v"]), float(row["recorded_omega"])) == step.command
                chosen = Command(float(row["policy_v"]), float(row["policy_omega"]))
                if driven_with == revision:
                    assert chosen == step.command
                    assert row["datapoints"] == ";".join(map(str, step.datapoints))
                    assert tuple(float(d) for d in row["distances"].split(";")) == step.distances
        # The memory the learner did not drive that episode with chooses otherwise somewhere.
        other = next(e for e, (r, _) in critique_session.driven.items() if r != revision)
        assert any(Command(float(r["policy_v"]), float(r["policy_omega"]))
                   != Command(float(r["recorded_v"]), float(r["recorded_omega"]))
                   for r in rows if int(r["episode"]) == other)


def test_the_evaluation_summary_gives_the_mean_differences(
        critique_session: CritiqueSession, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_memory(critique_session.memories[0], tmp_path / "m0.npz")
    assert offline("evaluate", critique_session.bag, "--memory", tmp_path / "m0.npz",
                   "-o", tmp_path / "all.csv") == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("episode 1 (train): 40 steps")
    assert lines[2].startswith("episode 3 (critique): 30 steps, mean |v - v_recorded| 0.000000 m/s, "
                               "mean |omega - omega_recorded| 0.000000 rad/s, identical at 30")
    assert lines[-1].startswith("all 4: 135 steps")


def test_segments_of_different_bags_are_summarized_apart_though_their_ids_collide(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Episode 1 of two sessions, and run 1 of two teleops: a summary line for each bag's."""
    for name, seed in (("a", 21), ("b", 22)):
        with TestBag(tmp_path / name) as bag:
            write_episode(bag, 1, "train", 1_000_000_000, states(11, seed), commands(11, seed))
    write_teleop(tmp_path / "teleop_a", [range(0, 20)])
    write_teleop(tmp_path / "teleop_b", [range(0, 15)])
    bags = [tmp_path / name for name in ("a", "b", "teleop_a", "teleop_b")]
    assert offline("memory", bags[0], "-o", tmp_path / "m.npz") == 0
    capsys.readouterr()
    assert offline("evaluate", *bags, "--memory", tmp_path / "m.npz", "-o", tmp_path / "e.csv") == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(": ")[:2] for line in lines[:-1]] == [
        [str(bags[0]), "episode 1 (train)"], [str(bags[1]), "episode 1 (train)"],
        [str(bags[2]), "run 1"], [str(bags[3]), "run 1"]]
    assert [line.split(": ")[2].split(",")[0] for line in lines[:-1]] == [
        "10 steps", "10 steps", "19 steps", "14 steps"]  # a teleop's first tick has no ball pose
    assert lines[-1].startswith("all 4: 53 steps")
