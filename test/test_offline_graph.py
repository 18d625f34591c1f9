"""The offline tools on a bag of a real session: the lockstep graph (simulator, teacher, learner
and critic over real DDS, stamped commands, controllers on sim time) recorded by the recorder
node, a few train episodes, critique episodes critiqued through /critic/critique, and a test
episode. Then, with the graph stopped:

    memory    the bag's demonstrations give the memory the learner had after the train episodes
    rebuild   the demonstrations and the recorded critiques give the learner's memory file
    evaluate  on the learner's own episodes, with the memory it drove with, the policy chooses
              exactly what the learner chose (its decisions)
    replay    the player replays the bag, with /clock, into a fresh learner, which records the
              same demonstrations: its memory file is the one after the train episodes

Everything compared is compared exactly (file bytes, floats); waits are for conditions with
generous timeouts (the machine is shared), and no assertion is about speed. The session runs
once for the module.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from lfd_experiment.graph import (
    ENDPOINTS,
    NodeProcess,
    executable_path,
    node_process,
    ros_arguments,
    wait_for_endpoints,
)
from lfd_learner.command import Command
from lfd_learner.messages import command_from_twist, to_ns
from lfd_learner.nodes import EVENT_QOS, STATUS_QOS
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import CritiqueRange, Decision, EpisodeEvent, MemoryStatus
from lfd_msgs.srv import Critique, Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
TIMEOUT = 60.0  # s to wait for anything over DDS: generous, as the machine is shared
RECEIVED = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
WARM_UP = 4  # index in I_train of the teacher's own first episode (about 8 steps)
TRAIN = (16, 32, 48)  # indices in I_train: teacher demonstrations of about 40, 70 and 35 steps
CRITIQUE_INDEX = 6  # in I_critiq, run twice: executed, critiqued, repeated (Fig. 2, lines 05-14)
TEST_INDEX = 1  # in I_test
RECORDED = ("/clock", "/odom", "/ball", "/cmd_vel", "/lfd/episode", "/lfd/decision", "/lfd/critique",
            "/lfd/memory")


@dataclass
class Session:
    directory: Path
    bag: Path
    memory_file: Path  # the learner's memory at the end
    memories: dict[int, Path]  # copies of the memory file by revision (0: after the train episodes)
    ends: list[EpisodeEvent]  # END events of the train, critique and test episodes, in order
    decisions: list[Decision]  # every decision the learner published
    critiques: int


def _start(processes: list[NodeProcess], directory: Path, package: str, executable: str,
           **parameters: object) -> NodeProcess:
    process = node_process(package, executable, log_dir=directory, arguments=ros_arguments(
        [PARAMETERS], parameters, node_name=executable))
    processes.append(process.start())
    return process


def _flushed(bag: Path) -> dict[str, int]:
    """Messages per topic the recorder has flushed to disk, by its metadata.yaml."""
    if not (bag / "metadata.yaml").exists():
        return {}
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


def _start_learner(processes: list[NodeProcess], directory: Path, memory_file: Path,
                   **parameters: object) -> NodeProcess:
    return _start(processes, directory, "lfd_learner", "learner", stamped_cmd=True,
                  use_sim_time=True, memory_file=str(memory_file), **parameters)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Session:
    """The recorded session; every node of it has stopped when the tests run."""
    directory = tmp_path_factory.mktemp("offline_graph")
    bag, memory_file = directory / "session", directory / "memory.npz"
    processes: list[NodeProcess] = []
    try:
        _start(processes, directory, "lfd_sim", "simulator", clock_mode="lockstep", stamped_cmd=True,
               initial_conditions=str(REPO / "config" / "initial_conditions.csv"))
        _start(processes, directory, "lfd_sim", "teacher", stamped_cmd=True, use_sim_time=True)
        _start_learner(processes, directory, memory_file)
        _start(processes, directory, "lfd_critic", "critic",
               critique_log=str(directory / "critiques.jsonl"), episode_dir="")
        # On sim time, as one records a graph on sim time (the log times are then sim time).
        recorder = _start(processes, directory, "lfd_bag", "recorder", output=str(bag),
                          use_sim_time=True, topics=list(RECORDED))
        with spinning_node("offline_graph_test") as node:
            return _run_session(node, directory, bag, memory_file, recorder)
    finally:
        for process in reversed(processes):
            process.stop()


def _run_session(node: Node, directory: Path, bag: Path, memory_file: Path,
                 recorder: NodeProcess) -> Session:
    ends: list[EpisodeEvent] = []
    decisions: list[Decision] = []
    statuses: list[MemoryStatus] = []
    node.create_subscription(EpisodeEvent, "lfd/episode",
                             lambda m: ends.append(m) if m.event == EpisodeEvent.END else None,
                             EVENT_QOS)
    node.create_subscription(Decision, "lfd/decision", decisions.append, RECEIVED)
    node.create_subscription(MemoryStatus, "lfd/memory", statuses.append, STATUS_QOS)
    reset = node.create_client(Reset, "/simulator/reset")
    critic = node.create_client(Critique, "/critic/critique")

    def run(phase: str, set_name: str, index: int) -> EpisodeEvent:
        response = call_service(reset, Reset.Request(phase=phase, set=set_name, index=index), TIMEOUT)
        assert response.success, response.message
        end = wait_for(lambda: [e for e in list(ends) if e.episode_id == response.episode_id], TIMEOUT)
        assert end, f"episode {response.episode_id} did not end"
        return end[0]

    def critique(end: EpisodeEvent, revision: int) -> None:
        """Half bad, half good; retried while the critic is still receiving the episode."""
        duration = (to_ns(end.end_stamp) - to_ns(end.start_stamp)) / 1e9
        ranges = [CritiqueRange(start=0.0, end=duration / 2, g=CritiqueRange.BAD),
                  CritiqueRange(start=duration / 2, end=duration, g=CritiqueRange.GOOD)]
        request = Critique.Request(episode_id=end.episode_id, ranges=ranges, source="test")

        def applied() -> Critique.Response | None:
            response = call_service(critic, request, TIMEOUT)
            assert response.success or "not completely received" in response.message, response.message
            return response if response.success else None
        response = wait_for(applied, TIMEOUT, interval=0.05)
        assert response and response.memory_revision == revision, response
        keep_memory(revision)

    memories: dict[int, Path] = {}

    def keep_memory(revision: int) -> None:
        """A copy of the memory file as it is at this revision (saved before it is announced)."""
        status = wait_for(lambda: [s for s in list(statuses) if s.revision == revision], TIMEOUT)
        assert status, f"no memory status of revision {revision}"
        memories[revision] = shutil.copy(memory_file, directory / f"memory_{revision}.npz")

    assert wait_for(lambda: statuses, TIMEOUT), "no learner"
    # Until every node is up and the recorder (on sim time: it subscribes once /clock runs, so
    # after the first reset) records every topic; this first episode is the teacher's own.
    run("teacher", "train", WARM_UP)
    wait_for_endpoints(node, {topic: (publishers, {*subscribers, "recorder"})
                              for topic, (publishers, subscribers) in ENDPOINTS.items()}, TIMEOUT)

    episodes = [run("train", "train", index) for index in TRAIN]
    datapoints = sum(e.steps for e in episodes)
    assert wait_for(lambda: [s for s in list(statuses) if s.datapoints == datapoints], TIMEOUT), (
        f"the learner did not record the {datapoints} steps of the train episodes (it falls behind "
        f"the lockstep graph on a loaded machine): {statuses[-1:]}; {_warnings(directory)}")
    keep_memory(0)
    for revision in (1, 2):
        episodes.append(run("critique", "critiq", CRITIQUE_INDEX))
        critique(episodes[-1], revision)
    episodes.append(run("test", "test", TEST_INDEX))
    driven = sum(e.steps + 1 for e in episodes[len(TRAIN):])  # the last state is acted on too
    assert wait_for(lambda: len(decisions) == driven, TIMEOUT), (len(decisions), driven)

    # Everything on disk before the recorder stops: the critiques, decisions and episode events.
    expected = {"/lfd/critique": 2, "/lfd/decision": driven}
    assert wait_for(lambda: all(_flushed(bag).get(t, 0) >= n for t, n in expected.items())
                    and _flushed(bag).get("/lfd/episode", 0) >= 2 * len(episodes), TIMEOUT), \
        (_flushed(bag), _warnings(directory))
    assert recorder.stop() == 0
    return Session(directory, bag, memory_file, memories, episodes, decisions, 2)


def _warnings(directory: Path) -> list[str]:
    """The warnings and errors the session's nodes logged."""
    return [line for log in sorted(directory.glob("*.log")) for line in log.read_text().splitlines()
            if line.startswith(("[WARN]", "[ERROR]"))]


def offline(*args: object) -> subprocess.CompletedProcess[str]:
    """`ros2 run lfd_bag offline args...`."""
    command = [str(executable_path("lfd_bag", "offline")), *map(str, args), "--params", str(PARAMETERS)]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)


def test_the_bags_demonstrations_give_the_memory_after_the_train_episodes(session: Session) -> None:
    output = session.directory / "from_demonstrations.npz"
    result = offline("memory", session.bag, "-o", output)
    assert result.returncode == 0, result.stderr
    assert output.read_bytes() == session.memories[0].read_bytes()


def test_the_rebuild_is_the_learners_memory_file_byte_for_byte(session: Session) -> None:
    output = session.directory / "rebuilt.npz"
    result = offline("rebuild", session.bag, "-o", output)
    assert result.returncode == 0, result.stderr
    assert "and 2 critiques" in result.stdout
    assert output.read_bytes() == session.memory_file.read_bytes()
    assert session.memory_file.read_bytes() == session.memories[2].read_bytes()


def test_the_policy_chooses_what_the_learner_chose_on_its_own_episodes(session: Session) -> None:
    """Each driven episode evaluated with the memory of the revision its decisions name: the
    policy's command at every step is the learner's decision, and the command it sent."""
    driven = {e.episode_id: e for e in session.ends if e.phase in ("critique", "test")}
    for revision, memory in session.memories.items():
        decisions = {(d.episode_id, d.step): d for d in session.decisions
                     if d.memory_revision == revision and to_ns(d.header.stamp)
                     < to_ns(driven[d.episode_id].end_stamp)}
        if not decisions:
            continue
        output = session.directory / f"evaluation_{revision}.csv"
        result = offline("evaluate", session.bag, "--memory", memory, "-o", output,
                         "--phases", "critique", "test")
        assert result.returncode == 0, result.stderr
        with output.open() as file:
            rows = {(int(r["episode"]), int(r["step"])): r for r in csv.DictReader(file)}
        for key, decision in decisions.items():
            row = rows[key]
            assert int(row["stamp_ns"]) == to_ns(decision.header.stamp)
            sent = command_from_twist(decision.command)
            assert Command(float(row["policy_v"]), float(row["policy_omega"])) == sent
            assert Command(float(row["recorded_v"]), float(row["recorded_omega"])) == sent
            assert row["datapoints"] == ";".join(map(str, decision.datapoint))
            assert [float(d) for d in row["distances"].split(";")] == list(decision.distance)
        episodes = {episode for episode, _ in decisions}
        assert len([key for key in rows if key[0] in episodes]) == len(decisions)


def test_replayed_with_its_clock_the_bag_teaches_a_fresh_learner_the_same(
        session: Session, node_processes: list, tmp_path: Path) -> None:
    """The player replays the inputs, commands, episodes and the simulator's /clock in the
    order they were published (message_order sent) at the recorded speed: a fresh learner
    records the same demonstrations, and drives the first critique episode (the one driven
    with the memory of the train episodes) as the original learner did. The replay is open loop
    at the speed of the lockstep run: the learner's stale-input stop (a safety feature of the
    live robot, not under test here) is given 5 s of sim time, so that a loaded machine delays
    the replay without changing what the learner does."""
    memory_file = tmp_path / "replayed.npz"
    with spinning_node("offline_replay_test") as node:
        decisions: list[Decision] = []
        statuses: list[MemoryStatus] = []
        node.create_subscription(Decision, "lfd/decision", decisions.append, RECEIVED)
        node.create_subscription(MemoryStatus, "lfd/memory", statuses.append, STATUS_QOS)
        _start_learner(node_processes, tmp_path, memory_file, input_timeout=5.0)
        assert wait_for(lambda: statuses, TIMEOUT), "no learner"
        player = _start(node_processes, tmp_path, "lfd_bag", "player", bag=str(session.bag),
                        message_order="sent", wait_for_subscribers=1,
                        topics=["/clock", "/odom", "/ball", "/cmd_vel", "/lfd/episode"])
        assert wait_for(lambda: player.poll() is not None, TIMEOUT), "the player did not finish"
        assert player.poll() == 0, player.log_path.read_text()
        datapoints = sum(e.steps for e in session.ends if e.phase == "train")
        assert wait_for(lambda: [s for s in list(statuses) if s.datapoints == datapoints], TIMEOUT), \
            statuses[-1:]
        assert memory_file.read_bytes() == session.memories[0].read_bytes()

        first = next(e for e in session.ends if e.phase == "critique")
        original = [d for d in session.decisions if d.episode_id == first.episode_id]
        assert wait_for(lambda: len([d for d in list(decisions) if d.episode_id == first.episode_id])
                        >= len(original), TIMEOUT)
        replayed = [d for d in decisions if d.episode_id == first.episode_id]
        assert replayed == original
